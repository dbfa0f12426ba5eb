#pragma once
// Vectorised trilinear sampling of a run of consecutive samples along one ray, with
// Highway and runtime dispatch: one binary uses SSE4, AVX2 or AVX-512, whichever the
// processor has. Same arithmetic, in the same order, as VoxelSampler::trilinear.
#include <cstddef>
#include <cstdint>

#include "core/volume.h"

namespace voxray {

struct SimdVolume {
  const std::uint8_t* data = nullptr;
  std::size_t bytes = 0;  // size of `data`: gathers read 4 bytes and must stay inside
  ScalarType type = ScalarType::u8;
  std::int32_t stride_y = 0, stride_z = 0;  // in voxels
  std::int32_t dx = 0, dy = 0, dz = 0;      // upper-neighbour offsets in voxels (0 on a 1-voxel axis)
  float max[3] = {0, 0, 0};                 // n - 1 per axis
  std::int32_t lower_max[3] = {0, 0, 0};    // max(n - 2, 0) per axis
};

// Whether `volume` can use the vectorised path: uint8, uint16, int16 or float32 voxels,
// and few enough voxels for 32-bit gather offsets.
bool simdSupports(const Volume& volume);
SimdVolume makeSimdVolume(const Volume& volume);

// out[i] = trilinear value at origin + t_i * direction (index space), where
// t_i = t0 + (float(first + i) + j) * step, for i in [0, count). count <= kSimdRunMax.
inline constexpr int kSimdRunMax = 64;
void sampleRun(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
               float step, int first, int count, float* out);

// The instruction set the dispatcher picked, for --stats and the benchmark.
const char* simdTargetName();

}  // namespace voxray
