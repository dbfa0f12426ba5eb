#pragma once
// Empty-space skipping: a min/max grid over bricks of the volume, built once per volume,
// turned into an occupancy map for the current transfer function (rebuilt on every TF
// change in well under a millisecond). A ray that finds itself in an unoccupied brick
// jumps to the first sample past the brick; the samples it skips are ones whose
// contribution is exactly zero, so the picture does not change.
#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

#include "core/render_params.h"
#include "core/transfer_function.h"
#include "core/volume.h"

namespace voxray {

inline constexpr int kBrickShift = 3;  // bricks of 8^3 voxels (the shader's too)
inline constexpr int kBrickSize = 1 << kBrickShift;

struct BrickGrid {
  int shift = kBrickShift;  // bricks of 2^shift voxels on a side
  glm::ivec3 bricks{0};  // ceil(dims / 2^shift)
  // Min and max voxel value of each brick, over the voxels that any sample inside the
  // brick can read: the brick's voxels plus one voxel on every side (trilinear taps
  // and rounding at the brick's edges).
  std::vector<glm::vec2> range;
  std::size_t index(glm::ivec3 b) const { return (std::size_t(b.z) * bricks.y + b.y) * bricks.x + b.x; }
  int size() const { return 1 << shift; }  // voxels on a side
};

// `shift`: bricks of 2^shift voxels on a side (1 to 6).
BrickGrid buildBrickGrid(const Volume& volume, int shift = kBrickShift);

// 1 where a brick may contribute under `params` (mode, TF, iso value), else 0. Modes
// that need every sample (MIP, MinIP, average) get all ones.
std::vector<std::uint8_t> occupancy(const BrickGrid& grid, const TransferTable& tf, const RenderParams& params);

}  // namespace voxray
