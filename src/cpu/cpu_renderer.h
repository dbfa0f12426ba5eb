#pragma once
// The CPU ray marcher: DESIGN.md §5 over image tiles, in parallel with oneTBB.
// The same parameters give the same image whatever the thread count (every pixel
// depends only on its own coordinates and frame index).
#include <cstdint>

#include "core/empty_space.h"
#include "core/image.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "core/volume.h"

namespace voxray {

struct RenderStats {
  double ms = 0.0;
  std::uint64_t samples = 0;  // volume samples taken (gradient and bisection fetches not counted)
  int threads = 0;
};

// `tf` is the baked table (uncorrected); the opacity correction for the step is done
// here. threads <= 0 uses every hardware thread. `grid`: the volume's brick grid for
// empty-space skipping (built here when null and params.mode.w asks for skipping).
Image renderCpu(const Volume& volume, const RenderParams& params, const TransferTable& tf, int threads = 0,
                RenderStats* stats = nullptr, const BrickGrid* grid = nullptr);

// A ray in world space and the interval [t0, t1] where it is inside the volume box and
// every clip half-space; empty when t0 >= t1.
struct RayInterval {
  glm::vec3 origin, direction;  // world; direction unit length
  float t0, t1;
};
RayInterval primaryRay(const RenderParams& params, int x, int y);

}  // namespace voxray
