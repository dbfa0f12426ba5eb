#pragma once
// The CPU ray marcher: DESIGN.md §5 over image tiles, in parallel with oneTBB.
// The same parameters give the same image whatever the thread count (every pixel
// depends only on its own coordinates and frame index).
#include <cstdint>
#include <vector>

#include "core/empty_space.h"
#include "core/image.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "core/volume.h"
#include "cpu/cell_mask.h"
#include "cpu/simd_sampler.h"

namespace voxray {

// The most worker threads a render may ask for (the CLI's --threads, Python's threads=):
// far above any machine's cores, low enough that a typo does not build a huge TBB arena.
inline constexpr int kMaxRenderThreads = 1024;

struct RenderStats {
  double ms = 0.0;
  std::uint64_t samples = 0;  // volume samples taken (gradient and bisection fetches not counted)
  int threads = 0;
};

// A pixel rectangle [x0, x1) x [y0, y1), rows top-down as in Image.
struct PixelRect {
  int x0 = 0, y0 = 0, x1 = 0, y1 = 0;
};

// The CPU renderer's MIP and MinIP walk bricks of 4^3 (docs/RENDERING.md, "Empty-space
// skipping"): their keys, a brick's maximum or minimum, are tighter, so fewer samples are taken
// (chest MIP 24.8 M -> 15.0 M a 512^2 frame), which pays for twice the bricks to walk. Composite
// and isosurface, which also test a bit per cell (cpu/cell_mask.h), and the shader keep
// kBrickShift.
inline constexpr int kExtremeBrickShift = 2;

// The CPU renderer with its state, as GlRenderer has it: the volume and its brick grids
// (built once), and the TF with what derives from it. The viewer renders with it frame by
// frame and tile by tile when the OpenGL at hand is a software one.
class CpuRenderer {
 public:
  // Keeps a reference to `volume`, which must outlive the renderer. `grid`: the volume's
  // brick grid of kBrickShift when the caller has it (copied), else built here when skipping
  // needs it.
  explicit CpuRenderer(const Volume& volume, const BrickGrid* grid = nullptr);
  // `tf` is the baked table (uncorrected); the opacity correction for params' step, the
  // occupancy map for params' mode and, for composite and isosurface with 8- and 16-bit
  // voxels, the cell mask (cpu/cell_mask.h: the brain's in ~9 ms on two cores, made again only
  // when the interval of values that can show changes) are made here, on `threads` threads as
  // addFrame counts them.
  void setTransferFunction(const TransferTable& tf, const RenderParams& params, int threads = 0);
  // Adds frame `frame` of the progressive sequence (its jitter offsets) for the pixels of
  // `rect` to `sum`, an image of params' size, background included. threads <= 0 uses
  // every hardware thread. Needs setTransferFunction with the same step and mode.
  void addFrame(const RenderParams& params, int frame, PixelRect rect, Image& sum, int threads = 0,
                RenderStats* stats = nullptr) const;
  // Builds what pays only over several frames: the y-pair copy of an 8-bit volume (yPairs,
  // twice the volume's memory; 18-25 ms on two cores for the brain's 35 M voxels, where a
  // one-shot 512² frame takes 100-250 ms). Whoever renders several frames with one renderer
  // says so here, once: the viewer, the benchmark, a turntable (SceneRenderer's pictures), and
  // renderCpu for a picture of several progressive frames. Until then the sampler reads the
  // volume itself, with the same numbers. On `threads` threads, as addFrame counts them.
  void prepareForManyFrames(int threads = 0);
  // For the benchmark's ablation (bench/ablation.py): with false, the next setTransferFunction
  // builds no cell mask, so the kernels test no cells and compact nothing; the bricks are still
  // leapt over. The picture is the same.
  void useCellMask(bool use) { use_cell_mask_ = use; }

 private:
  // The brick grid that params' mode skips by: grid_ for composite, isosurface and average,
  // extreme_grid_ for MIP and MinIP. Each is built (at its shift) when a mode first needs it.
  const BrickGrid& skippingGrid(const RenderParams& params) const;
  BrickGrid& skippingGrid(const RenderParams& params) {
    return const_cast<BrickGrid&>(static_cast<const CpuRenderer&>(*this).skippingGrid(params));
  }

  const Volume& volume_;
  BrickGrid grid_;          // kBrickShift
  BrickGrid extreme_grid_;  // kExtremeBrickShift
  TransferTable tf_, tf_step_;
  std::vector<float> tf_step_channels_;  // tf_step_ channel by channel, for the composite kernel
  glm::ivec2 visible_cells_{0, -1};  // table cells of tf_step_ that can be visible (composite kernel)
  std::vector<std::uint8_t> occupied_;
  std::vector<float> occupied_keys_;  // the same as floats, for the rays' walks side by side
  YPairCopy y_pairs_;  // of an 8-bit volume (prepareForManyFrames), for the vectorised sampler
  CellMask cell_mask_;  // composite and isosurface: the cells that can hold a value that shows
  glm::dvec2 cell_mask_values_{0.0};  // the interval of values it was built for
  bool compact_by_cell_mask_ = false;  // the composite kernel compacts its samples by it (setTransferFunction)
  bool use_cell_mask_ = true;
};

// One whole picture: the mean of params' progressive frames (one frame without jitter).
// `tf` is the baked table (uncorrected). threads <= 0 uses every hardware thread.
// `grid`: the volume's brick grid for empty-space skipping (built here when null and
// params.mode.w asks for skipping).
Image renderCpu(const Volume& volume, const RenderParams& params, const TransferTable& tf, int threads = 0,
                RenderStats* stats = nullptr, const BrickGrid* grid = nullptr);
// The same with a renderer that is kept from picture to picture (a turntable), so that its
// brick grid is built once: sets its TF from `tf` and `params`, then renders.
Image renderCpu(CpuRenderer& renderer, const RenderParams& params, const TransferTable& tf, int threads = 0,
                RenderStats* stats = nullptr);

// A ray in world space and the interval [t0, t1] where it is inside the volume box and
// every clip half-space; empty when t0 >= t1.
struct RayInterval {
  glm::vec3 origin, direction;  // world; direction unit length
  float t0, t1;
};
RayInterval primaryRay(const RenderParams& params, int x, int y);

}  // namespace voxray
