#include "cpu/cpu_renderer.h"

#include <algorithm>
#include <atomic>
#include <bit>
#include <chrono>
#include <cmath>
#include <limits>

#if defined(__SSE__)
#include <xmmintrin.h>
#endif

#include <glm/gtc/type_ptr.hpp>
#include <tbb/blocked_range2d.h>
#include <tbb/task_arena.h>

#include "core/blue_noise.h"
#include "core/error.h"
#include "core/empty_space.h"
#include "cpu/cell_mask.h"
#include "cpu/parallel.h"
#include "cpu/sampler.h"
#include "cpu/simd_sampler.h"

namespace voxray {

namespace {

// MIP and MinIP: the modes whose bricks are keyed by their maximum or minimum (extreme_grid_).
bool extremeMode(const RenderParams& p) { return p.mode.x == kModeMip || p.mode.x == kModeMinip; }

// Denormal floats (a specular power of a small N·H, a tiny step-corrected opacity) cost a
// microcode assist of ~100 cycles per operation on x86: a third of a shaded composite
// frame of the brain went there (1380 -> 990 ms, one thread). What they add is far below
// what an 8- or 16-bit pixel can show, so tiles render with flush-to-zero and
// denormals-are-zero, as Embree and OSPRay ask of their callers; the thread's own mode
// comes back when the tile is done.
class FlushDenormalsScope {
 public:
#if defined(__SSE__)
  FlushDenormalsScope() : saved_(_mm_getcsr()) { _mm_setcsr(saved_ | kFlushToZero | kDenormalsAreZero); }
  ~FlushDenormalsScope() { _mm_setcsr(saved_); }
  FlushDenormalsScope(const FlushDenormalsScope&) = delete;
  FlushDenormalsScope& operator=(const FlushDenormalsScope&) = delete;

 private:
  static constexpr unsigned kFlushToZero = 0x8000, kDenormalsAreZero = 0x0040;  // MXCSR bits
  unsigned saved_;
#endif
};

constexpr int kTileSize = 16;
constexpr int kBisectionSteps = 10;
// Samples per vectorised composite call at most (the kernel itself stops at early exit).
constexpr int kCompositeRun = 256;

// Everything a ray needs, in index space, with the parameter t still in world units.
struct IndexRay {
  glm::vec3 origin, direction;  // index space; |direction| is voxels per world unit
  glm::vec3 world_origin, world_direction;
  glm::vec3 inverse_direction;  // 1 / direction, for brick exits
  float t0, t1;
};

// The cells of the table (entries c, c + 1) in which the alpha can be above 0, as
// [first, last] (empty when the table is transparent everywhere). Found once per TF.
glm::ivec2 visibleCells(const TransferTable& table) {
  const int entries = int(table.rgba.size());
  int first = entries, last = -1;
  for (int e = 0; e < entries; ++e)
    if (table.rgba[e].a > 0.0f) first = std::min(first, e), last = e;
  return {std::max(first - 1, 0), last < 0 ? -1 : std::min(last, entries - 2)};
}

// The values a sample must have to fall in the table cells [first, last] of `table`, widened
// by a margin for the rounding of the kernel's interpolation and table coordinate: a cell
// mask of this interval leaves out no sample the TF can show. Unbounded on a side where the
// cells reach the table's end (the table clamps there).
glm::dvec2 visibleValues(const TransferTable& table, glm::ivec2 cells) {
  const double infinity = std::numeric_limits<double>::infinity();
  const int last_cell = int(table.rgba.size()) - 2;
  if (cells.x > cells.y) return {infinity, -infinity};  // nothing visible
  if (!(table.scale > 0.0f) || !std::isfinite(table.scale)) return {-infinity, infinity};
  const double width = 1.0 / double(table.scale);  // a cell's width in values
  const double lo = cells.x <= 0 ? -infinity : double(table.lo) + cells.x * width;
  const double hi = cells.y >= last_cell ? infinity : double(table.lo) + (cells.y + 1) * width;
  const double margin = 1e-5 * (std::abs(double(table.lo)) + (last_cell + 1) * width + 1.0);
  return {lo - margin, hi + margin};
}

// The values at or above `iso`, widened as visibleValues.
glm::dvec2 atOrAbove(float iso) {
  return {double(iso) - 1e-5 * (std::abs(double(iso)) + 1.0), std::numeric_limits<double>::infinity()};
}

// Ray i of a batch from primaryRays.
IndexRay rayAt(const PrimaryRays& rays, int i) {
  IndexRay ray;
  for (int c = 0; c < 3; ++c) {
    ray.origin[c] = rays.origin[c][i], ray.direction[c] = rays.direction[c][i];
    ray.inverse_direction[c] = rays.inverse_direction[c][i];
    ray.world_origin[c] = rays.world_origin[c][i], ray.world_direction[c] = rays.world_direction[c][i];
  }
  ray.t0 = rays.t0[i], ray.t1 = rays.t1[i];
  return ray;
}

// Whether the composite kernel gathers each run's samples in the cell mask ahead of its fetches
// (SimdComposite::compact): where the mask holds under half of the cells of the bricks the walk
// keeps. Each vector of samples then costs a test against the mask whatever follows; the
// samples left out save their fetch, their TF lookup and, in a vector that shows, their share of
// the shading. Measured (AMD EPYC, two threads, 512², against no compacting): the chest composite,
// whose mask holds 0.29 of its occupied bricks' cells, took 0.88 of the time; the brain
// composite, 0.83, took 1.09 (docs/RENDERING.md).
bool compactsByCellMask(const CellMask& mask, const BrickGrid& grid, const std::vector<std::uint8_t>& occupied) {
  std::int64_t bricks = 0;
  for (std::uint8_t o : occupied) bricks += o;
  const std::int64_t brick_cells = std::int64_t(1) << (3 * grid.shift);
  return 2 * mask.cells < bricks * brick_cells;
}

// The per-sample work, one instance per voxel type. No allocation, virtual call or
// branch on the scene inside the sample loops beyond the mode switch per ray.
template <typename T>
class Marcher {
 public:
  Marcher(const Volume& volume, const RenderParams& p, const TransferTable& tf, const TransferTable& tf_step,
          const std::vector<float>& tf_step_channels,
          glm::ivec2 visible_cells, const BrickGrid& grid, const std::vector<std::uint8_t>& occupied,
          const std::vector<float>& occupied_keys, const YPairCopy& y_pairs, const CellMask& cell_mask,
          bool compact_by_cell_mask)
      : sampler_(volume), p_(p), tf_(tf), tf_step_(tf_step), noise_(blueNoise()), grid_(grid), occupied_(occupied),
        occupied_keys_(occupied_keys) {
    skipping_ = p.mode.w != 0 && !occupied.empty();
    step_ = p.dims.w;
    nearest_ = p.mode.y == kInterpNearest;
    shading_ = p.shadingControl.w != 0.0f;
    headlight_ = p.shadingControl.z != 0.0f;
    h_ = p.shadingControl.y;
    gradient_to_world_ = glm::mat3(p.gradientToWorld);
    simd_ = simdSupports(volume) && !nearest_;  // the vectorised sampler is trilinear only
    if (simd_) {
      simd_volume_ = makeSimdVolume(volume, &y_pairs);
      simd_terms_.tf_channels = tf_step_channels.data();
      simd_terms_.tf_rgba = simd_volume_.plain_loads ? &tf_step.rgba[0].x : nullptr;
      simd_terms_.tf_size = int(tf_step.rgba.size());
      simd_terms_.tf_lo = tf_step.lo;
      simd_terms_.tf_scale = tf_step.scale;
      simd_terms_.tf_visible_first_cell = visible_cells.x;
      simd_terms_.tf_visible_last_cell = visible_cells.y;
      simd_terms_.shading = shading_;
      simd_terms_.headlight = headlight_;
      simd_terms_.threshold = p.shadingControl.x;
      simd_terms_.gradient_h = h_;
      for (int c = 0; c < 3; ++c)
        for (int r = 0; r < 3; ++r) simd_terms_.gradient_to_world[3 * c + r] = gradient_to_world_[c][r];
      for (int a = 0; a < 3; ++a) simd_terms_.light_position[a] = p.lightPosition[a], simd_terms_.light_color[a] = p.lightColor[a];
      simd_terms_.ambient = p.shadingTerms.x;
      simd_terms_.diffuse = p.shadingTerms.y;
      simd_terms_.specular = p.shadingTerms.z;
      simd_terms_.shininess = p.shadingTerms.w;
      cell_mask_ = cell_mask.empty() ? nullptr : cell_mask.data();  // built for this mode (setTransferFunction)
      simd_terms_.cell_mask = cell_mask_;
      simd_terms_.compact = cell_mask_ && compact_by_cell_mask;
    }
  }

  // Colour (premultiplied) and alpha of one pixel in one frame, background included.
  // Where the previous ray of a tile row found its MIP (MinIP) extreme, for the next one.
  struct ExtremeHint {
    bool valid = false;
    float t_begin = 0.0f, t_end = 0.0f;  // the t of the run of samples that last raised (lowered) it
  };
  glm::vec4 pixel(const IndexRay& ray, int x, int y, int frame, std::uint64_t& samples, ExtremeHint& hint) const {
    glm::vec4 acc(0.0f);  // C (rgb) and A
    if (ray.t0 < ray.t1) {
      const float j = jitter(x, y, frame);
      switch (p_.mode.x) {
        case kModeComposite: acc = composite(ray, j, samples); break;
        case kModeAccumulate: acc = accumulate(ray, j, samples); break;
        case kModeMip:
        case kModeMinip:
        case kModeAverage: acc = reduce(ray, j, samples, hint); break;
        case kModeIsosurface: acc = isosurface(ray, j, samples); break;
        default: break;
      }
    }
    return withBackground(acc);
  }

  // Adds the pixels [x0, x1) x [y0, y1) of frame `frame` to `sum`.
  void addTile(int x0, int x1, int y0, int y1, int frame, Image& sum, std::uint64_t& samples) const {
    if (p_.mode.x == kModeIsosurface && simd_) return addIsosurfaceTile(x0, x1, y0, y1, frame, sum, samples);
    PrimaryRays rays;
    if (walksSideBySide() && (p_.mode.x == kModeMip || p_.mode.x == kModeMinip)) {
      // MIP and MinIP with skipping, in strips of kPrimaryRayBatch columns: after a strip's first
      // row, the rays of each row walk their bricks side by side, from the guesses of the row
      // above (column_hints).
      for (int strip = x0; strip < x1; strip += kPrimaryRayBatch) {
        const int strip_end = std::min(x1, strip + kPrimaryRayBatch);
        ExtremeHint column_hints[kPrimaryRayBatch];
        ExtremeHint hint;  // from ray to ray along the strip's first row
        forEachRayOfRow(strip, strip_end, y0, rays, [&](int x, const IndexRay& ray) {
          sum.at(x, y0) += pixel(ray, x, y0, frame, samples, hint);
          column_hints[x - strip] = hint;
        });
        for (int y = y0 + 1; y < y1; ++y) addExtremeRow(strip, strip_end - strip, y, frame, rays, column_hints, sum, samples);
      }
      return;
    }
    const bool composite_rows = walksSideBySide() && simd_ && p_.mode.x == kModeComposite;
    for (int y = y0; y < y1; ++y) {
      if (composite_rows) {
        for (int batch = x0; batch < x1; batch += kPrimaryRayBatch)
          addCompositeRow(batch, std::min(kPrimaryRayBatch, x1 - batch), y, frame, rays, sum, samples);
        continue;
      }
      ExtremeHint hint;  // from ray to ray along the row
      forEachRayOfRow(x0, x1, y, rays, [&](int x, const IndexRay& ray) { sum.at(x, y) += pixel(ray, x, y, frame, samples, hint); });
    }
  }

 private:
  // Calls visit(x, ray) for the pixels [x0, x1) of row y, their rays set up a batch at a time.
  template <typename Visit>
  void forEachRayOfRow(int x0, int x1, int y, PrimaryRays& rays, Visit&& visit) const {
    for (int batch = x0; batch < x1; batch += kPrimaryRayBatch) {
      const int count = std::min(kPrimaryRayBatch, x1 - batch);
      primaryRays(p_, batch, y, count, rays);
      for (int i = 0; i < count; ++i) visit(batch + i, rayAt(rays, i));
    }
  }

  glm::vec4 withBackground(glm::vec4 acc) const {
    float rest = 1.0f - acc.a;
    return glm::vec4(glm::vec3(acc) + rest * glm::vec3(p_.background), acc.a + rest * p_.background.a);
  }

  [[gnu::always_inline]] float value(glm::vec3 p) const { return sampler_.sample(p, nearest_); }

  // Empty-space skipping is decided once per brick a ray enters (core/empty_space.h): the
  // brick holding a position.
  [[gnu::always_inline]] std::size_t brickAt(glm::vec3 pos) const {
    glm::vec3 c = sampler_.clampToCentres(pos);
    const int shift = grid_.shift;
    return grid_.index({int(c.x) >> shift, int(c.y) >> shift, int(c.z) >> shift});
  }
  // The lattice index of the first sample t0 + (k + j)·Δ at or past t (as a float: it may
  // be negative or huge). Every walk below derives its sample indices from this one rule.
  [[gnu::always_inline]] float latticeIndexAtOrPast(const IndexRay& ray, float t, float j) const {
    return std::ceil((t - ray.t0) / step_ - j);
  }
  // The t of lattice sample k, the other way round.
  [[gnu::always_inline]] float sampleT(const IndexRay& ray, int k, float j) const { return ray.t0 + (float(k) + j) * step_; }
  // The position of a ray's first lattice sample, where its walks start.
  glm::vec3 firstSample(const IndexRay& ray, float j) const { return ray.origin + sampleT(ray, 0, j) * ray.direction; }
  // The lattice offset j of pixel (x, y) in frame `frame`: blue noise, or 0.5 without jitter.
  float jitter(int x, int y, int frame) const { return p_.march.y != 0.0f ? jitterOffset(noise_, x, y, frame) : 0.5f; }
  // The index of the first sample at or past t_exit, and at least k + 1.
  [[gnu::always_inline]] int firstSampleAfter(const IndexRay& ray, float t_exit, int k, float j) const {
    float next = latticeIndexAtOrPast(ray, t_exit, j);
    return next > float(k) ? int(std::min(next, 1e8f)) : k + 1;
  }
  // The DDA's start in the brick holding `pos`: per axis the t of the next boundary, the t
  // between boundaries, the step of the brick index, and how many bricks are left before the
  // grid ends; and the brick's index. The scalar walk (nextBrickEntry) and the rows' walk side by
  // side (walkBricks) start from it.
  struct DdaStart {
    float next[3], delta[3];
    std::ptrdiff_t index_step[3];
    int left[3];
    std::ptrdiff_t index;
  };
  [[gnu::always_inline]] DdaStart ddaStart(const IndexRay& ray, glm::vec3 pos) const {
    const float infinity = std::numeric_limits<float>::infinity();
    glm::vec3 c = sampler_.clampToCentres(pos);
    const int shift = grid_.shift;
    glm::ivec3 b(int(c.x) >> shift, int(c.y) >> shift, int(c.z) >> shift);
    DdaStart start;
    const std::ptrdiff_t stride[3] = {1, grid_.bricks.x, std::ptrdiff_t(grid_.bricks.x) * grid_.bricks.y};
    for (int a = 0; a < 3; ++a) {
      float d = ray.direction[a];
      start.index_step[a] = d > 0.0f ? stride[a] : -stride[a];
      start.left[a] = d > 0.0f ? grid_.bricks[a] - 1 - b[a] : b[a];
      if (d == 0.0f) {
        start.next[a] = start.delta[a] = infinity;
        continue;
      }
      float boundary = float((d > 0.0f ? b[a] + 1 : b[a]) << shift);
      start.next[a] = (boundary - ray.origin[a]) * ray.inverse_direction[a];
      start.delta[a] = float(grid_.size()) * std::abs(ray.inverse_direction[a]);
    }
    start.index = std::ptrdiff_t(grid_.index(b));
    return start;
  }
  // From a brick to skip (the one holding `pos`), walks the bricks the ray passes through
  // (3D DDA: one compare and add per brick, no division) to the first one for which
  // stop(brick index, t where the ray enters it) holds (occupied; for MIP, able to raise
  // the maximum) and returns
  // the t where the ray enters it (infinity when none is left before t1). Where the
  // samples resume, their own bricks decide again, so the samples taken are those that
  // checking brick by brick at each sample would take; a sample right on a boundary that
  // falls either way lies within the skipped brick's one-voxel apron (so it is
  // transparent there, or cannot change the maximum).
  template <typename Stop>
  float nextBrickEntry(const IndexRay& ray, glm::vec3 pos, Stop&& stop) const {
    const float infinity = std::numeric_limits<float>::infinity();
    // The walk's state in scalars, not indexed arrays, so that it stays in registers.
    const DdaStart start = ddaStart(ray, pos);
    const float delta[3] = {start.delta[0], start.delta[1], start.delta[2]};
    const std::ptrdiff_t index_step[3] = {start.index_step[0], start.index_step[1], start.index_step[2]};
    float tx = start.next[0], ty = start.next[1], tz = start.next[2];
    int lx = start.left[0], ly = start.left[1], lz = start.left[2];
    std::ptrdiff_t index = start.index;
    // Crosses into the next brick along one axis; false where the grid ends there (the
    // half-voxel shell outside the voxel centres belongs to the edge bricks).
    auto cross = [&](float& t, int& left_on_axis, float step_t, std::ptrdiff_t step_index) {
      if (left_on_axis == 0) {
        t = infinity;
        return false;
      }
      --left_on_axis;
      t += step_t;
      index += step_index;
      return true;
    };
    for (;;) {
      float t_entry;
      bool moved;
      if (tx <= ty && tx <= tz) {
        t_entry = tx;
        if (!(t_entry < ray.t1)) return infinity;
        moved = cross(tx, lx, delta[0], index_step[0]);
      } else if (ty <= tz) {
        t_entry = ty;
        if (!(t_entry < ray.t1)) return infinity;
        moved = cross(ty, ly, delta[1], index_step[1]);
      } else {
        t_entry = tz;
        if (!(t_entry < ray.t1)) return infinity;
        moved = cross(tz, lz, delta[2], index_step[2]);
      }
      if (moved && stop(std::size_t(index), t_entry)) return t_entry;
    }
  }

  // Empty-space skipping over the ray's lattice t0 + (k + j)·Δ < t1 (composite, accumulate,
  // isosurface; MIP, MinIP and average without skipping): calls visit(k, end) for runs [k, end)
  // of at most `longest` samples, in order, until visit returns false (having set `end` past the
  // last sample it took). With `skip`, the brick holding a run's first sample is checked once:
  // where it is unoccupied, the DDA walks on to the next occupied brick; else the run goes on
  // through the bricks after it up to the entry of the first unoccupied one, found by the same
  // DDA. That takes the samples that checking each brick would take, plus at most boundary
  // samples in an unoccupied brick's apron, which are transparent. Returns the number of
  // samples taken.
  template <typename Visit>
  [[gnu::always_inline]] std::uint64_t forEachKeptRun(const IndexRay& ray, float j, int n, int longest, bool skip,
                                                       Visit&& visit) const {
    float brick_end = skip ? -1.0f : std::numeric_limits<float>::infinity();
    std::uint64_t taken = 0;
    for (int k = 0; k < n;) {
      float t = sampleT(ray, k, j);
      if (t >= brick_end) {
        glm::vec3 pos = ray.origin + t * ray.direction;
        if (!occupied(brickAt(pos))) {
          k = firstSampleAfter(ray, nextBrickEntry(ray, pos, [this](std::size_t b, float) { return occupied(b); }), k, j);
          continue;
        }
        // The walk goes no further than this run can reach: an isosurface or an opaque
        // composite ray usually ends within it, and the next run walks on from there.
        const float t_reach = sampleT(ray, k + longest, j);
        brick_end =
            nextBrickEntry(ray, pos, [&](std::size_t b, float t_entry) { return t_entry >= t_reach || !occupied(b); });
      }
      int end = runEnd(ray, k, n, longest, brick_end, j);
      bool go_on = visit(k, end);
      taken += std::uint64_t(end - k);
      if (!go_on) break;
      k = end;
    }
    return taken;
  }
  // Composite, accumulate and isosurface keep the occupied bricks.
  [[gnu::always_inline]] bool occupied(std::size_t brick) const { return occupied_[brick] != 0; }
  // The same walk one sample at a time: visit(k, t, pos) for every kept sample until it
  // returns false.
  template <typename Visit>
  [[gnu::always_inline]] std::uint64_t forEachKeptSample(const IndexRay& ray, float j, int n, Visit&& visit) const {
    return forEachKeptRun(ray, j, n, n, skipping_, [&](int k, int& end) {
      for (int i = k; i < end; ++i) {
        float t = sampleT(ray, i, j);
        if (!visit(i, t, ray.origin + t * ray.direction)) {
          end = i + 1;
          return false;
        }
      }
      return true;
    });
  }

  // MIP and MinIP with skipping. The maximum of a set of samples does not depend on the order
  // they are taken in, so a ray may take first the samples likely to hold its maximum (for
  // MinIP its minimum), then every brick that can still pass it, and the result is the same.
  // Front to back from the start, the maximum grows slowly and most bricks before the brightest
  // are sampled.
  //
  // Where to start (the guess): the t interval of the run of samples (up to 64) that last raised
  // a neighbouring ray's extreme (ExtremeHint): neighbouring rays cross nearly the same bricks at
  // nearly the same t. Along the first row of a tile, the ray before in the row; along the other
  // rows, the ray above. The first ray of a tile starts with its brick of the highest maximum
  // (the lowest minimum), found by one walk over its bricks.
  //
  // Then, front to back, every stretch of consecutive bricks that can still pass the extreme,
  // less the guess, each stretch one call per up to kSimdRunMax samples (after the guess few
  // bricks pass, and a stretch is one call instead of one per brick). The samples of the lattice
  // are shared out between the bricks by the t where the DDA enters each; a sample that rounding
  // gives to a neighbour lies within the brick's one-voxel apron, which its range covers. Every
  // sample that can pass the extreme is taken, once (the pieces share no sample). Along the first
  // row of a tile each ray walks its bricks on its own, a stretch passing the extreme as it was
  // when the stretch began (extremeFirst); along the other rows the rays of the row walk side by
  // side (walkBricks: addExtremeRow), their stretches passing the extreme as it was after the
  // guess, and a stretch whose bricks can no longer pass when the ray comes to it is dropped.
  //
  // Measured: taking the brightest brick first instead of front to back, chest 39.9 M → 23.4 M
  // samples; starting from the neighbour's interval instead of listing every brick of every ray
  // (a third of a brain MIP frame), chest MIP −23 %, brain MIP −19 %; the rows' walks side by
  // side (docs/RENDERING.md).
  //
  // Calls visit(brick, t_begin, t_end) for the bricks the ray crosses, front to back from the
  // one holding `first` (the first from t = -infinity, the last to +infinity), until visit
  // returns false; returns whether every brick was visited.
  template <typename Visit>
  bool forEachBrickSpan(const IndexRay& ray, glm::vec3 first, Visit&& visit) const {
    std::size_t brick = brickAt(first);
    float t_begin = -std::numeric_limits<float>::infinity();
    bool stopped = false;
    nextBrickEntry(ray, first, [&](std::size_t next, float t_entry) {
      stopped = !visit(brick, t_begin, t_entry);
      brick = next, t_begin = t_entry;
      return stopped;
    });
    return !stopped && visit(brick, t_begin, std::numeric_limits<float>::infinity());
  }
  // A brick's maximum for MIP, minus its minimum for MinIP: larger may change the result more.
  float extremeKey(std::size_t brick, bool mip) const { return mip ? grid_.range[brick].y : -grid_.range[brick].x; }
  // The interval of the ray's brick with the largest key (the first of equal ones); invalid
  // where no brick has a finite value.
  ExtremeHint brightestBrick(const IndexRay& ray, glm::vec3 first, bool mip) const {
    ExtremeHint best;
    float best_key = -std::numeric_limits<float>::infinity();
    forEachBrickSpan(ray, first, [&](std::size_t brick, float t_begin, float t_end) {
      const float key = extremeKey(brick, mip);
      if (key > best_key) best_key = key, best = {true, t_begin, t_end};
      return true;
    });
    return best;
  }

  // One ray of MIP, MinIP or average: the minimum, maximum and sum of the samples taken so far
  // (the vectorised kernel folds only the one the mode reads, and leaves the others at their
  // starting values), and for MIP and MinIP with skipping, the guess it took first and the
  // samples taken.
  struct Reduction {
    const IndexRay* ray = nullptr;
    float j = 0.5f;
    int n = 0;  // lattice samples on the ray
    float lo = std::numeric_limits<float>::infinity(), hi = -std::numeric_limits<float>::infinity();
    double sum = 0.0;
    int skipped = 0;  // samples that are not finite (NaN or Inf voxels): left out of all three
    ExtremeHint hint;  // the guess, then the run that last moved the extreme
    float guess_begin = 0.0f, guess_end = 0.0f;
    std::int64_t taken = 0;
  };
  Reduction startReduction(const IndexRay& ray, float j) const {
    Reduction r;
    r.ray = &ray, r.j = j, r.n = sampleCount(ray, j);
    return r;
  }
  bool mipMode() const { return p_.mode.x == kModeMip; }
  // The key a brick must pass to change the result.
  float extremeBar(const Reduction& r) const { return mipMode() ? r.hi : -r.lo; }
  // Folds samples [k, end) into r, to the first that reaches the volume's extreme: no sample
  // exceeds the volume's maximum (or falls below its minimum), so once there the rest of the ray
  // cannot change the result. Sets `end` past the last sample folded; false once the ray can stop.
  bool reduceSamples(Reduction& r, int k, int& end) const {
    const float infinity = std::numeric_limits<float>::infinity();
    const float stop_hi = p_.mode.x == kModeMip ? p_.dataRange.y : infinity;
    const float stop_lo = p_.mode.x == kModeMinip ? p_.dataRange.x : -infinity;
    if (simd_) {  // the run in one vectorised call
      // Only what the mode reads is folded (reductionColor, extremeBar).
      const int mode = p_.mode.x;
      end = k + reduceRun(simd_volume_, glm::value_ptr(r.ray->origin), glm::value_ptr(r.ray->direction), r.ray->t0, r.j, step_, k, end - k, stop_lo, stop_hi,
                          mode == kModeMinip ? &r.lo : nullptr, mode == kModeMip ? &r.hi : nullptr,
                          mode == kModeAverage ? &r.sum : nullptr, &r.skipped);
      return r.hi < stop_hi && r.lo > stop_lo;
    }
    for (int i = k; i < end; ++i) {
      float v = value(r.ray->origin + sampleT(*r.ray, i, r.j) * r.ray->direction);
      if (!std::isfinite(v)) {
        ++r.skipped;
        continue;
      }
      r.lo = std::min(r.lo, v);
      r.hi = std::max(r.hi, v);
      r.sum += v;
      if (r.hi >= stop_hi || r.lo <= stop_lo) {
        end = i + 1;
        return false;
      }
    }
    return true;
  }
  // The lattice samples of [t_begin, t_end) in runs of up to kSimdRunMax samples, until the ray
  // can stop (then false); keeps in r.hint the t of the last run that moved the extreme (from its
  // first sample to the one after it).
  bool takeInterval(Reduction& r, float t_begin, float t_end) const {
    const IndexRay& ray = *r.ray;
    auto firstAtOrPast = [&](float t) { return int(std::clamp(latticeIndexAtOrPast(ray, t, r.j), 0.0f, float(r.n))); };
    bool go_on = true;
    for (int k = firstAtOrPast(t_begin), last = firstAtOrPast(t_end); go_on && k < last;) {
      int end = std::min(last, k + kSimdRunMax);
      const float before = extremeBar(r);
      go_on = reduceSamples(r, k, end);
      if (extremeBar(r) != before) r.hint = {true, sampleT(ray, k, r.j), sampleT(ray, end, r.j)};
      r.taken += end - k;
      k = end;
    }
    return go_on;
  }
  // Takes the guess first: r.hint as the caller set it (the neighbour's), else the ray's
  // brightest brick. False once the ray can stop, or where it has no finite value.
  bool takeGuess(Reduction& r, glm::vec3 first) const {
    if (!r.hint.valid) r.hint = brightestBrick(*r.ray, first, mipMode());
    if (!r.hint.valid) return false;  // no finite value on the ray
    r.guess_begin = r.hint.t_begin, r.guess_end = r.hint.t_end;
    return takeInterval(r, r.guess_begin, r.guess_end);
  }
  // [t_begin, t_end) less the guess; false once the ray can stop.
  bool takeOutsideGuess(Reduction& r, float t_begin, float t_end) const {
    if (t_begin < r.guess_begin && !takeInterval(r, t_begin, std::min(t_end, r.guess_begin))) return false;
    return !(t_end > r.guess_end) || takeInterval(r, std::max(t_begin, r.guess_end), t_end);
  }
  // The first ray's walk: its bricks one at a time.
  void extremeFirst(Reduction& r) const {
    const IndexRay& ray = *r.ray;
    const glm::vec3 first = firstSample(ray, r.j);
    if (!takeGuess(r, first)) return;
    const bool mip = mipMode();
    bool open = false;  // a stretch of bricks that can pass `stretch_bar`, from stretch_begin
    float stretch_begin = 0.0f, stretch_bar = 0.0f;
    const bool walked = forEachBrickSpan(ray, first, [&](std::size_t brick, float t_begin, float) {
      const float key = extremeKey(brick, mip);
      if (open && !(key > stretch_bar)) {
        open = false;
        if (!takeOutsideGuess(r, stretch_begin, t_begin)) return false;  // the ray can stop
      }
      if (!open && key > extremeBar(r)) open = true, stretch_begin = t_begin, stretch_bar = extremeBar(r);
      return true;
    });
    if (walked && open) takeOutsideGuess(r, stretch_begin, std::numeric_limits<float>::infinity());
  }
  // The colour of a reduction: the maximum, minimum or mean of the finite samples (NaN, so
  // transparent, when there is none) through the TF.
  glm::vec4 reductionColor(const Reduction& r) const {
    float v = p_.mode.x == kModeMip ? r.hi : p_.mode.x == kModeMinip ? r.lo : float(r.sum / double(r.n - r.skipped));
    glm::vec4 c = tf_.lookup(v);
    return glm::vec4(glm::vec3(c) * c.a, c.a);
  }

  // The walk side by side (walkBricks): every lane not walking (clearWalk, before any lane is
  // set), then lane i set to walk the bricks of `ray` from the one holding `first`, those with a
  // key above `bar` passing.
  static void clearWalk(BrickWalk& walk) {
    const float infinity = std::numeric_limits<float>::infinity();
    for (int i = 0; i < BrickWalk::kLanes; ++i) {  // every lane set: the kernel reads whole vectors
      walk.walking[i] = 0, walk.index[i] = 0, walk.entry[i] = -infinity, walk.t1[i] = 0.0f, walk.bar[i] = infinity;
      for (int a = 0; a < 3; ++a)
        walk.next[a][i] = walk.delta[a][i] = infinity, walk.left[a][i] = 0, walk.index_step[a][i] = 0;
    }
    walk.started = false;
  }
  void setWalkLane(BrickWalk& walk, int i, const IndexRay& ray, glm::vec3 first, float bar) const {
    const DdaStart start = ddaStart(ray, first);
    for (int a = 0; a < 3; ++a) {
      walk.next[a][i] = start.next[a], walk.delta[a][i] = start.delta[a];
      walk.left[a][i] = start.left[a], walk.index_step[a][i] = std::int32_t(start.index_step[a]);
    }
    walk.index[i] = std::int32_t(start.index), walk.t1[i] = ray.t1, walk.bar[i] = bar;
    walk.walking[i] = 1;
  }
  // Whether the rays of a tile row can walk their bricks side by side: with skipping, and brick
  // indices (twice them for the MIP keys) in 32-bit lanes.
  bool walksSideBySide() const { return skipping_ && grid_.range.size() < (std::size_t(1) << 30); }
  // Walks lanes [0, count) of `walk` to their ends, and calls take(i, t_begin, t_end, key) for
  // each stretch of consecutive passing bricks of lane i, front to back (key: the stretch's
  // largest; t_end +infinity for the stretch that ends the ray), until take returns false for
  // that lane. After each call of walkBricks, once every lane's stretches from it are taken,
  // calls stepped(taking), which may clear taking[i] to stop lane i.
  template <typename Take, typename Stepped>
  void forEachPassingStretch(const float* keys, int key_shift, bool negate, BrickWalk& walk, int count, Take&& take,
                             Stepped&& stepped) const {
    const float infinity = std::numeric_limits<float>::infinity();
    // Per lane: a stretch of passing bricks from stretch_begin, its largest key so far.
    bool taking[kPrimaryRayBatch], open[kPrimaryRayBatch] = {};
    float stretch_begin[kPrimaryRayBatch], stretch_key[kPrimaryRayBatch];
    for (int i = 0; i < count; ++i) taking[i] = walk.walking[i] != 0;
    auto close = [&](int i, float t_end) {
      open[i] = false;
      return take(i, stretch_begin[i], t_end, stretch_key[i]);
    };
    for (bool any = true; any;) {
      walkBricks(keys, key_shift, negate, walk, count);
      for (int i = 0; i < count; ++i) {
        if (!taking[i]) continue;
        const int slots = walk.slots[i];
        const std::uint64_t passes = walk.passes[i];
        for (int s = 0; s < slots && taking[i];) {
          const std::uint64_t from_s = passes >> s;  // s < 64
          if (!open[i]) {  // on to the next passing brick
            if (from_s == 0) break;
            s += std::countr_zero(from_s);
            if (s >= slots) break;
            open[i] = true, stretch_begin[i] = walk.t_entry[s][i], stretch_key[i] = -infinity;
          }
          const int end = std::min(slots, s + std::countr_one(passes >> s));
          for (; s < end; ++s) stretch_key[i] = std::max(stretch_key[i], walk.key[s][i]);
          if (s < slots && !close(i, walk.t_entry[s][i])) taking[i] = false;
        }
        if (!walk.walking[i]) {  // the walk ended: a stretch still open runs on to +infinity
          if (taking[i] && open[i]) close(i, infinity);
          taking[i] = false;
        }
      }
      stepped(taking);
      any = false;
      for (int i = 0; i < count; ++i) {
        if (!taking[i]) walk.walking[i] = 0;
        any = any || taking[i];
      }
    }
  }
  template <typename Take>
  void forEachPassingStretch(const float* keys, int key_shift, bool negate, BrickWalk& walk, int count, Take&& take) const {
    forEachPassingStretch(keys, key_shift, negate, walk, count, take, [](const bool*) {});
  }
  // The lattice samples of the stretch [t_begin, t_end) as forEachKeptRun takes them: from the
  // first at or past t_begin to the last below t_end (runEnd's test), in runs of at most
  // `longest`; visit(k, end) until it returns false (having set `end` past the last sample it
  // took), then false. Adds the samples to `taken`.
  template <typename Visit>
  bool forEachRunOfStretch(const IndexRay& ray, float j, int n, float t_begin, float t_end, int longest,
                           std::uint64_t& taken, Visit&& visit) const {
    int k = int(std::clamp(latticeIndexAtOrPast(ray, t_begin, j), 0.0f, float(n)));
    for (; k < n && sampleT(ray, k, j) < t_end;) {
      int end = runEnd(ray, k, n, longest, t_end, j);
      const bool go_on = visit(k, end);
      taken += std::uint64_t(end - k);
      if (!go_on) return false;
      k = end;
    }
    return true;
  }

  // The rays [x0, x0 + count) of row y, set up in `ray` (from `rays`), and `walk` cleared; calls
  // start(i, j) for each ray i that meets the volume (j its jitter), which may set its lane.
  template <typename Start>
  void startRow(int x0, int count, int y, int frame, PrimaryRays& rays, IndexRay* ray, BrickWalk& walk, Start&& start) const {
    primaryRays(p_, x0, y, count, rays);
    clearWalk(walk);
    for (int i = 0; i < count; ++i) {
      ray[i] = rayAt(rays, i);
      if (ray[i].t0 < ray[i].t1) start(i, jitter(x0 + i, y, frame));  // else background only
    }
  }

  // MIP and MinIP with skipping, a row [x0, x0 + count) of a tile strip after its first: the
  // rays' guesses from the row above (`column_hints`, which keep this row's for the next), their
  // walks side by side, then each ray's stretches. Adds the pixels to `sum`.
  void addExtremeRow(int x0, int count, int y, int frame, PrimaryRays& rays, ExtremeHint* column_hints, Image& sum,
                     std::uint64_t& samples) const {
    IndexRay ray[kPrimaryRayBatch];
    Reduction r[kPrimaryRayBatch];
    BrickWalk walk;
    startRow(x0, count, y, frame, rays, ray, walk, [&](int i, float j) {
      r[i] = startReduction(ray[i], j);
      if (r[i].n == 0) return;
      r[i].hint = column_hints[i];
      const glm::vec3 first = firstSample(ray[i], j);
      if (takeGuess(r[i], first)) setWalkLane(walk, i, ray[i], first, extremeBar(r[i]));
    });
    // A stretch is taken where its bricks can still pass the ray's extreme (false once it can stop).
    forEachPassingStretch(mipMode() ? &grid_.range[0].y : &grid_.range[0].x, 1, !mipMode(), walk, count,
                          [&](int i, float t_begin, float t_end, float key) {
                            return !(key > extremeBar(r[i])) || takeOutsideGuess(r[i], t_begin, t_end);
                          });
    for (int i = 0; i < count; ++i) {
      glm::vec4 acc(0.0f);
      if (ray[i].t0 < ray[i].t1 && r[i].n > 0) {
        acc = reductionColor(r[i]);
        samples += std::uint64_t(r[i].taken);
        column_hints[i] = r[i].hint;
      }
      sum.at(x0 + i, y) += withBackground(acc);
    }
  }

  // One ray of the vectorised composite: the colour so far (premultiplied) and its
  // transmittance, and its runs of samples still to composite.
  struct CompositeRay {
    const IndexRay* ray = nullptr;
    float j = 0.5f;
    int n = 0;  // lattice samples on the ray
    float rgb[3] = {0.0f, 0.0f, 0.0f};
    float transmittance = 1.0f;
    // Runs of samples gathered for compositeRays (addCompositeRow): a call has a set-up of ~100
    // cycles, and a walk step gives a chest composite ray ~2.3 occupied stretches (at most 8 runs
    // in the bench scenes at 512² and 1024²; more than kMaxRanges are composited in two calls).
    static constexpr int kMaxRanges = 32;
    SampleRange ranges[kMaxRanges];
    int range_count = 0;
  };
  void startComposite(CompositeRay& c, const IndexRay& ray, float j) const {
    c.ray = &ray, c.j = j, c.n = sampleCount(ray, j);
  }
  // Composites samples [k, end) in one vectorised call (colour, TF, shading and blending); false
  // once the ray is opaque enough to stop, `end` then past the last sample used.
  bool compositeSamples(CompositeRay& c, int k, int& end) const {
    c.ranges[0] = {k, end}, c.range_count = 1;
    bool going_on = true;
    std::uint64_t used = 0;
    compositeGathered(&c, 1, &going_on, used);
    if (!going_on) end = k + int(used);
    return going_on;
  }
  // Composites the runs gathered in rays c[0, count) in one vectorised call, and adds the samples
  // used to `samples`; going_on[i] = false for each ray i that is then opaque enough to stop.
  void compositeGathered(CompositeRay* c, int count, bool* going_on, std::uint64_t& samples) const {
    CompositeJob jobs[kPrimaryRayBatch];
    int ray_of[kPrimaryRayBatch], job_count = 0;
    for (int i = 0; i < count; ++i) {
      if (c[i].range_count == 0) continue;
      CompositeJob& job = jobs[job_count];
      const IndexRay& ray = *c[i].ray;
      job.origin = glm::value_ptr(ray.origin), job.direction = glm::value_ptr(ray.direction);
      job.world_origin = glm::value_ptr(ray.world_origin), job.world_direction = glm::value_ptr(ray.world_direction);
      job.t0 = ray.t0, job.j = c[i].j;
      job.ranges = c[i].ranges, job.range_count = c[i].range_count;
      job.color = c[i].rgb, job.transmittance = &c[i].transmittance;
      ray_of[job_count++] = i;
      c[i].range_count = 0;
    }
    if (job_count == 0) return;
    const float stop = 1.0f - p_.march.x;
    compositeRays(simd_volume_, simd_terms_, step_, stop, jobs, job_count);
    // The kernel stops a ray at the sample that brings T to `stop` or below, and only there.
    for (int k = 0; k < job_count; ++k) {
      samples += std::uint64_t(jobs[k].used);
      if (!(*jobs[k].transmittance > stop)) going_on[ray_of[k]] = false;
    }
  }
  // Adds the run [k, end) to c.ranges, compositing them first where they are full; false once the
  // ray is opaque enough to stop.
  bool gatherRange(CompositeRay& c, int k, int end, std::uint64_t& samples) const {
    bool going_on = true;
    if (c.range_count == CompositeRay::kMaxRanges) compositeGathered(&c, 1, &going_on, samples);
    if (!going_on) return false;
    c.ranges[c.range_count++] = {k, end};
    return true;
  }
  glm::vec4 compositeColor(const CompositeRay& c) const { return glm::vec4(c.rgb[0], c.rgb[1], c.rgb[2], 1.0f - c.transmittance); }

  // Composite with skipping and the vectorised kernel, the rays [x0, x0 + count) of row y: their
  // bricks walked side by side, then each ray's occupied stretches composited front to back in
  // runs, as composite() does. Adds the pixels to `sum`.
  void addCompositeRow(int x0, int count, int y, int frame, PrimaryRays& rays, Image& sum, std::uint64_t& samples) const {
    IndexRay ray[kPrimaryRayBatch];
    CompositeRay c[kPrimaryRayBatch];
    BrickWalk walk;
    startRow(x0, count, y, frame, rays, ray, walk, [&](int i, float j) {
      startComposite(c[i], ray[i], j);
      if (c[i].n > 0) setWalkLane(walk, i, ray[i], firstSample(ray[i], j), 0.5f);
    });
    // The lanes' runs from one step of the walk are composited in one call.
    std::uint64_t gathered = 0;  // not counted: compositeGathered counts the samples used
    forEachPassingStretch(
        occupied_keys_.data(), 0, false, walk, count,
        [&](int i, float t_begin, float t_end, float) {
          return forEachRunOfStretch(ray[i], c[i].j, c[i].n, t_begin, t_end, kCompositeRun, gathered,
                                     [&](int k, int& end) { return gatherRange(c[i], k, end, samples); });
        },
        [&](bool* taking) { compositeGathered(c, count, taking, samples); });
    for (int i = 0; i < count; ++i) sum.at(x0 + i, y) += withBackground(compositeColor(c[i]));
  }

  // The end of a run of samples from k that the vectorised sampler takes in one call:
  // at most `longest`, and none at or past t_limit (the current brick's exit).
  [[gnu::always_inline]] int runEnd(const IndexRay& ray, int k, int n, int longest, float t_limit, float j) const {
    int end = std::min(n, k + longest);
    if (t_limit < std::numeric_limits<float>::infinity()) {
      float first_outside = latticeIndexAtOrPast(ray, t_limit, j);
      end = std::min(end, std::max(k + 1, int(std::min(first_outside, 1e8f))));
      // The per-sample walkers (and the shader) test t >= t_limit on each sample's rounded
      // t; end the run where that test would, so both take the same samples.
      while (end > k + 1 && sampleT(ray, end - 1, j) >= t_limit) --end;
    }
    return end;
  }
  // Number of samples t0 + (k + j)·Δ below t1.
  int sampleCount(const IndexRay& ray, float j) const {
    float n = latticeIndexAtOrPast(ray, ray.t1, j);
    return n > 0.0f ? int(std::min(n, 1e8f)) : 0;
  }

  // Blinn-Phong at p_index (t along the ray), from the central differences there. The
  // vectorised kernels shade as this does (BlinnPhong in simd_sampler.cpp).
  glm::vec3 shade(glm::vec3 color, glm::vec3 p_index, float t, const IndexRay& ray) const {
    glm::vec3 points[6];
    float values[6];
    gradientPoints(p_index, points);
    for (int i = 0; i < 6; ++i) values[i] = value(points[i]);
    glm::vec3 g = gradient_to_world_ * (centralDifferences(values) / (2.0f * h_));
    float len = glm::length(g);
    glm::vec3 n = len > 0.0f ? -g / len : glm::vec3(0.0f);
    glm::vec3 l = headlight_ ? -ray.world_direction
                             : glm::normalize(glm::vec3(p_.lightPosition) - (ray.world_origin + t * ray.world_direction));
    glm::vec3 h = glm::normalize(l - ray.world_direction);
    glm::vec3 light(p_.lightColor);
    float diffuse = std::max(glm::dot(n, l), 0.0f);
    float specular = p_.shadingTerms.z > 0.0f ? std::pow(std::max(glm::dot(n, h), 0.0f), p_.shadingTerms.w) : 0.0f;
    return color * (p_.shadingTerms.x + p_.shadingTerms.y * diffuse) * light + p_.shadingTerms.z * specular * light;
  }
  // The six points of the central differences at p (index space): p + h e_x, p - h e_x, then
  // y, then z; and the differences f(p + h e_a) - f(p - h e_a) from their values. Shared by
  // shade() and the isosurface batches.
  void gradientPoints(glm::vec3 p, glm::vec3 points[6]) const {
    for (int a = 0; a < 3; ++a) {
      glm::vec3 offset(0.0f);
      offset[a] = h_;
      points[2 * a] = p + offset;
      points[2 * a + 1] = p - offset;
    }
  }
  static glm::vec3 centralDifferences(const float values[6]) {
    return {values[0] - values[1], values[2] - values[3], values[4] - values[5]};
  }

  glm::vec4 composite(const IndexRay& ray, float j, std::uint64_t& samples) const {
    int n = sampleCount(ray, j);
    glm::vec3 color(0.0f);
    float alpha = 0.0f;
    const float early_exit = p_.march.x, threshold = p_.shadingControl.x;
    // Blends one sample front to back; false once the ray is opaque enough to stop.
    auto blend = [&](glm::vec3 rgb, float a) {
      float w = (1.0f - alpha) * a;
      color += w * rgb;
      alpha += w;
      return alpha < early_exit;
    };
    if (simd_) {  // the vectorised kernel composites whole runs
      CompositeRay c;
      startComposite(c, ray, j);
      samples += forEachKeptRun(ray, j, n, kCompositeRun, skipping_, [&](int k, int& end) { return compositeSamples(c, k, end); });
      return compositeColor(c);
    }
    samples += forEachKeptSample(ray, j, n, [&](int, float t, glm::vec3 pos) {
      float v = value(pos);
      glm::vec4 c = tf_step_.lookup(v);
      if (c.a <= 0.0f) return true;
      glm::vec3 rgb(c);
      if (shading_ && v >= threshold) rgb = shade(rgb, pos, t, ray);
      return blend(rgb, c.a);
    });
    return glm::vec4(color, alpha);
  }

  glm::vec4 accumulate(const IndexRay& ray, float j, std::uint64_t& samples) const {
    int n = sampleCount(ray, j);
    float acc = 0.0f;  // the lab's samples are grey (s, s, s, s): C and A stay equal
    const float weight = p_.march.z, early_exit = p_.march.x;
    // Scalar on purpose, as the isosurface search (204 -> 450 ms vectorised on lab1).
    samples += forEachKeptSample(ray, j, n, [&](int, float, glm::vec3 pos) {
      const float v = value(pos);  // a value that is not finite (NaN or Inf voxels) adds nothing
      float s = std::isfinite(v) ? glm::clamp((v - p_.tfRange.x) * p_.tfRange.z, 0.0f, 1.0f) : 0.0f;
      acc += weight * (1.0f - acc) * s;
      return acc < early_exit;
    });
    return glm::vec4(acc);
  }

  glm::vec4 reduce(const IndexRay& ray, float j, std::uint64_t& samples, ExtremeHint& hint) const {
    Reduction r = startReduction(ray, j);
    if (r.n == 0) return glm::vec4(0.0f);
    // MIP skips a brick whose maximum cannot raise the running maximum, MinIP one whose
    // minimum cannot lower the running minimum (extremeFirst): the result is exactly the same.
    if (skipping_ && (p_.mode.x == kModeMip || p_.mode.x == kModeMinip)) {
      r.hint = hint;
      extremeFirst(r);
      hint = r.hint;
      samples += std::uint64_t(r.taken);
    } else {
      samples += forEachKeptRun(ray, j, r.n, kSimdRunMax, false, [&](int k, int& end) { return reduceSamples(r, k, end); });
    }
    return reductionColor(r);
  }

  glm::vec4 isosurface(const IndexRay& ray, float j, std::uint64_t& samples) const {
    float t_below, t_above;
    if (!isosurfaceSearch(ray, j, samples, t_below, t_above)) return glm::vec4(0.0f);
    const float t_hit = t_below == t_above ? t_below : bisect(ray, t_below, t_above, p_.march.w);
    glm::vec3 rgb(tf_.lookup(p_.march.w));  // the surface's colour: the TF at the iso value, shaded at the hit
    if (shading_) rgb = shade(rgb, ray.origin + t_hit * ray.direction, t_hit, ray);
    return glm::vec4(rgb, 1.0f);
  }

  // With the vectorised kernels: each ray of the tile is searched on its own (runs along it),
  // then the crossings are refined and their gradients taken side by side, a ray a lane, in
  // batches. One ray at a time, the ten bisection steps and six gradient samples were scalar
  // trilinear samples, as many per hit as the search took vectorised. The same samples and
  // comparisons, so the same hits (up to the kernels' rounding, as everywhere they are used).
  void addIsosurfaceTile(int x0, int x1, int y0, int y1, int frame, Image& sum, std::uint64_t& samples) const {
    constexpr int kBatch = 64;  // a multiple of kSimdBatchMultiple; ~13 KB on the stack
    struct Hit {
      int x, y;
      IndexRay ray;
    };
    Hit hits[kBatch];
    alignas(64) float ox[kBatch], oy[kBatch], oz[kBatch], dx[kBatch], dy[kBatch], dz[kBatch];
    alignas(64) float t_below[kBatch], t_above[kBatch], t_hit[kBatch];
    alignas(64) float gx[6 * kBatch], gy[6 * kBatch], gz[6 * kBatch], g[6 * kBatch];
    alignas(64) float world_origin[3][kBatch], world_direction[3][kBatch], differences[3][kBatch];
    alignas(64) float red[kBatch], green[kBatch], blue[kBatch];
    int count = 0;
    auto finish = [&] {
      if (count == 0) return;
      // The rays one component an array, as the kernels read them, padded up to whole
      // vectors with copies of the first hit.
      const int padded = (count + kSimdBatchMultiple - 1) / kSimdBatchMultiple * kSimdBatchMultiple;
      for (int i = 0; i < padded; ++i) {
        const int from = i < count ? i : 0;
        const IndexRay& ray = hits[from].ray;
        ox[i] = ray.origin.x, oy[i] = ray.origin.y, oz[i] = ray.origin.z;
        dx[i] = ray.direction.x, dy[i] = ray.direction.y, dz[i] = ray.direction.z;
        t_below[i] = t_below[from], t_above[i] = t_above[from];
      }
      // A ray that starts inside has t_below = t_above = t0, which bisection keeps.
      bisectCrossings(simd_volume_, {ox, oy, oz, dx, dy, dz}, padded, t_below, t_above, p_.march.w, kBisectionSteps, t_hit);
      if (shading_) {
        for (int i = 0; i < padded; ++i) {
          const glm::vec3 p = i < count ? hits[i].ray.origin + t_hit[i] * hits[i].ray.direction : glm::vec3(0.0f);
          glm::vec3 points[6];
          gradientPoints(p, points);
          for (int k = 0; k < 6; ++k) gx[6 * i + k] = points[k].x, gy[6 * i + k] = points[k].y, gz[6 * i + k] = points[k].z;
        }
        samplePoints(simd_volume_, gx, gy, gz, 6 * padded, g);
      }
      // The TF's colour at the iso value, shaded side by side as the composite kernel shades.
      const glm::vec3 surface(tf_.lookup(p_.march.w));
      for (int i = 0; i < padded; ++i) red[i] = surface.r, green[i] = surface.g, blue[i] = surface.b;
      if (shading_) {
        for (int i = 0; i < padded; ++i) {
          const IndexRay& ray = hits[i < count ? i : 0].ray;
          for (int c = 0; c < 3; ++c) world_origin[c][i] = ray.world_origin[c], world_direction[c][i] = ray.world_direction[c];
          const glm::vec3 d = centralDifferences(g + 6 * i);
          differences[0][i] = d.x, differences[1][i] = d.y, differences[2][i] = d.z;
        }
        shadeHits(simd_terms_, {world_origin[0], world_origin[1], world_origin[2], world_direction[0], world_direction[1], world_direction[2]},
                  t_hit, differences[0], differences[1], differences[2], padded, red, green, blue);
      }
      for (int i = 0; i < count; ++i) sum.at(hits[i].x, hits[i].y) += withBackground(glm::vec4(red[i], green[i], blue[i], 1.0f));
      count = 0;
    };
    // A searched ray: a hit to refine and shade with the batch, or the background.
    auto add = [&](int x, int y, const IndexRay& ray, bool found, float below, float above) {
      if (!found) {
        sum.at(x, y) += withBackground(glm::vec4(0.0f));
        return;
      }
      hits[count] = {x, y, ray};
      t_below[count] = below, t_above[count] = above;
      if (++count == kBatch) finish();
    };
    PrimaryRays rays;
    for (int y = y0; y < y1; ++y) {
      if (walksSideBySide()) {  // the rays of the row walk their bricks side by side
        for (int batch = x0; batch < x1; batch += kPrimaryRayBatch) {
          const int n = std::min(kPrimaryRayBatch, x1 - batch);
          bool found[kPrimaryRayBatch];
          float below[kPrimaryRayBatch], above[kPrimaryRayBatch];
          searchIsosurfaceRow(batch, n, y, rays, frame, samples, found, below, above);
          for (int i = 0; i < n; ++i) add(batch + i, y, rayAt(rays, i), found[i], below[i], above[i]);
        }
        continue;
      }
      forEachRayOfRow(x0, x1, y, rays, [&](int x, const IndexRay& ray) {
        float below = 0.0f, above = 0.0f;
        const bool found = ray.t0 < ray.t1 && isosurfaceSearch(ray, jitter(x, y, frame), samples, below, above);
        add(x, y, ray, found, below, above);
      });
    }
    finish();
  }

  // The isosurface search with the vectorised kernel, the rays [x0, x0 + count) of row y (set up
  // in `rays`): where each enters inside, as isosurfaceSearch; then their bricks walked side by
  // side and each ray's occupied stretches searched front to back in runs. found[i], and the
  // bracket (below[i], above[i]] of ray i's first crossing.
  void searchIsosurfaceRow(int x0, int count, int y, PrimaryRays& rays, int frame, std::uint64_t& samples, bool* found,
                           float* below, float* above) const {
    IndexRay ray[kPrimaryRayBatch];
    float j[kPrimaryRayBatch] = {};
    int n[kPrimaryRayBatch] = {};
    BrickWalk walk;
    std::fill_n(found, count, false), std::fill_n(below, count, 0.0f), std::fill_n(above, count, 0.0f);
    startRow(x0, count, y, frame, rays, ray, walk, [&](int i, float jitter_i) {
      if (entersInside(ray[i])) {
        found[i] = true, below[i] = above[i] = ray[i].t0;
        return;
      }
      j[i] = jitter_i, n[i] = sampleCount(ray[i], j[i]);
      if (n[i] > 0) setWalkLane(walk, i, ray[i], firstSample(ray[i], j[i]), 0.5f);
    });
    forEachPassingStretch(occupied_keys_.data(), 0, false, walk, count, [&](int i, float t_begin, float t_end, float) {
      return forEachRunOfStretch(ray[i], j[i], n[i], t_begin, t_end, kSimdRunMax, samples, [&](int k, int& end) {
        return searchSamples(ray[i], j[i], k, end, found[i], below[i], above[i]);
      });
    });
  }

  // The vectorised search over samples [k, end): false at the first at or above the iso value,
  // `end` then past it, with found and the bracket (below, above] of the crossing (the sample
  // before it, taken or skipped: below iso; t0 for the first).
  [[gnu::always_inline]] bool searchSamples(const IndexRay& ray, float j, int k, int& end, bool& found, float& below,
                                            float& above) const {
    const int at = firstAtOrAbove(simd_volume_, glm::value_ptr(ray.origin), glm::value_ptr(ray.direction), ray.t0, j, step_, k, end - k, p_.march.w, cell_mask_);
    if (at == end - k) return true;
    end = k + at + 1;
    found = true;
    below = end > 1 ? sampleT(ray, end - 2, j) : ray.t0, above = sampleT(ray, end - 1, j);
    return false;
  }

  // Whether the ray enters inside the surface (its first point at or above iso, e.g. on a clip
  // plane). Not where its brick holds no value at or above iso (most rays enter in air; the
  // sample was a cache miss a ray).
  bool entersInside(const IndexRay& ray) const {
    const glm::vec3 entry = ray.origin + ray.t0 * ray.direction;
    if (skipping_ && !occupied(brickAt(entry))) return false;
    const float v = value(entry);
    return v >= p_.march.w && std::isfinite(v);
  }

  // The search along the ray: false where it misses the surface; else the bracket
  // (t_below, t_above] of the first crossing, or t_below = t_above = t0 where the ray starts
  // inside.
  bool isosurfaceSearch(const IndexRay& ray, float j, std::uint64_t& samples, float& t_below, float& t_above) const {
    const float iso = p_.march.w;
    float t_prev = ray.t0;
    int n = sampleCount(ray, j);
    bool found = false;
    if (entersInside(ray)) {
      t_below = t_above = ray.t0;  // the ray enters inside the surface (e.g. on a clip plane)
      return true;
    } else {
      // The previous lattice sample (taken or skipped: both lie below iso) brackets the hit.
      auto hit = [&](int k, float t) {
        if (k > 0) t_prev = sampleT(ray, k - 1, j);
        t_below = t_prev, t_above = t;
        found = true;
      };
      if (simd_) {  // runs through the occupied bricks, up to kSimdRunMax samples a call
        samples += forEachKeptRun(ray, j, n, kSimdRunMax, skipping_,
                                  [&](int k, int& end) { return searchSamples(ray, j, k, end, found, t_below, t_above); });
      } else {
        samples += forEachKeptSample(ray, j, n, [&](int k, float t, glm::vec3 pos) {
          float v = value(pos);
          if (!(v >= iso) || !std::isfinite(v)) return true;  // below, or not finite (never a hit)
          hit(k, t);
          return false;
        });
      }
    }
    return found;
  }

  // Refines a crossing of `iso` known to lie in (t_below, t_above].
  float bisect(const IndexRay& ray, float t_below, float t_above, float iso) const {
    for (int i = 0; i < kBisectionSteps; ++i) {
      float mid = 0.5f * (t_below + t_above);
      if (value(ray.origin + mid * ray.direction) >= iso)
        t_above = mid;
      else
        t_below = mid;
    }
    return 0.5f * (t_below + t_above);
  }

  VoxelSampler<T> sampler_;
  const RenderParams& p_;
  const TransferTable& tf_;       // as baked: MIP, MinIP, average, isosurface
  const TransferTable& tf_step_;  // alpha corrected for the step: composite
  const std::array<float, kBlueNoiseSize * kBlueNoiseSize>& noise_;
  const BrickGrid& grid_;
  const std::vector<std::uint8_t>& occupied_;
  const std::vector<float>& occupied_keys_;  // the same, 1 or 0, as the walk side by side reads it
  float step_;
  bool nearest_ = false, shading_ = false, headlight_ = false, skipping_ = false, simd_ = false;
  SimdVolume simd_volume_;
  SimdComposite simd_terms_;  // its world ray unused: each CompositeJob carries its own
  const std::uint8_t* cell_mask_ = nullptr;  // composite and isosurface: CpuRenderer's cell mask
  float h_;
  glm::mat3 gradient_to_world_;
};

}  // namespace

RayInterval primaryRay(const RenderParams& params, int x, int y) {
  PrimaryRays rays;
  primaryRays(params, x, y, 1, rays);
  const IndexRay r = rayAt(rays, 0);
  return {r.world_origin, r.world_direction, r.t0, r.t1};
}

CpuRenderer::CpuRenderer(const Volume& volume, const BrickGrid* grid) : volume_(volume) {
  if (grid) grid_ = *grid;
  VOXRAY_CHECK(grid_.shift == kBrickShift);
  extreme_grid_.shift = kExtremeBrickShift;  // built, at this shift, at the first MIP or MinIP
}

void CpuRenderer::setTransferFunction(const TransferTable& tf, const RenderParams& params, int threads) {
  tf_ = tf;
  tf_step_ = opacityCorrected(tf, params.dims.w, params.tfRange.w);
  visible_cells_ = visibleCells(tf_step_);
  tf_step_channels_ = channelMajor(&tf_step_.rgba[0].x, int(tf_step_.rgba.size()));
  occupied_.clear();
  if (params.mode.w != 0) {
    BrickGrid& grid = skippingGrid(params);
    if (grid.range.empty()) grid = buildBrickGrid(volume_, grid.shift);
    occupied_ = occupancy(grid, tf, params);
  }
  occupied_keys_.assign(occupied_.begin(), occupied_.end());
  // Within the bricks kept, the cells that can hold a visible value (composite) or one at or
  // above the iso value. Built again only when that interval changes (not for a new colour).
  const int mode = params.mode.x;
  if (use_cell_mask_ && params.mode.w != 0 && (mode == kModeComposite || mode == kModeIsosurface) &&
      params.mode.y != kInterpNearest && cellMaskSupports(volume_) && simdSupports(volume_)) {  // only the vectorised kernels read it
    const glm::dvec2 values = mode == kModeComposite ? visibleValues(tf_step_, visible_cells_) : atOrAbove(params.march.w);
    if (cell_mask_.empty() || values != cell_mask_values_) cell_mask_ = cellMask(volume_, values.x, values.y, threads);
    cell_mask_values_ = values;
  } else {
    cell_mask_ = {};
  }
  compact_by_cell_mask_ = !cell_mask_.empty() && compactsByCellMask(cell_mask_, skippingGrid(params), occupied_);
}

const BrickGrid& CpuRenderer::skippingGrid(const RenderParams& params) const {
  return extremeMode(params) ? extreme_grid_ : grid_;
}

void CpuRenderer::prepareForManyFrames(int threads) {
  if (y_pairs_.empty()) y_pairs_ = yPairs(volume_, threads);
}

void CpuRenderer::addFrame(const RenderParams& params, int frame, PixelRect rect, Image& sum, int threads,
                           RenderStats* stats) const {
  auto start = std::chrono::steady_clock::now();
  VOXRAY_CHECK(sum.width == params.image.x && sum.height == params.image.y);
  rect.x0 = std::max(rect.x0, 0), rect.y0 = std::max(rect.y0, 0);
  rect.x1 = std::min(rect.x1, sum.width), rect.y1 = std::min(rect.y1, sum.height);
  std::atomic<std::uint64_t> total_samples{0};
  const int thread_count = workerCount(threads);
  if (rect.x0 < rect.x1 && rect.y0 < rect.y1) {
    tbb::task_arena arena(thread_count);
    visitScalarType(volume_.type, [&](auto tag) {
      using T = decltype(tag);
      Marcher<T> marcher(volume_, params, tf_, tf_step_, tf_step_channels_, visible_cells_, skippingGrid(params), occupied_, occupied_keys_,
                         y_pairs_, cell_mask_, compact_by_cell_mask_);
      parallelFor(arena, tbb::blocked_range2d<int>(rect.y0, rect.y1, kTileSize, rect.x0, rect.x1, kTileSize),
                  [&](const tbb::blocked_range2d<int>& tile) {
                    FlushDenormalsScope flush_denormals;
                    std::uint64_t samples = 0;
                    marcher.addTile(tile.cols().begin(), tile.cols().end(), tile.rows().begin(), tile.rows().end(),
                                    frame, sum, samples);
                    total_samples += samples;
                  });
    });
  }
  if (stats) {
    stats->ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    stats->samples = total_samples.load();
    stats->threads = thread_count;
  }
}

Image renderCpu(const Volume& volume, const RenderParams& params, const TransferTable& tf, int threads,
                RenderStats* stats, const BrickGrid* grid) {
  CpuRenderer renderer(volume, grid);
  return renderCpu(renderer, params, tf, threads, stats);
}

Image renderCpu(CpuRenderer& renderer, const RenderParams& params, const TransferTable& tf, int threads,
                RenderStats* stats) {
  auto start = std::chrono::steady_clock::now();
  // Without jitter every frame is the same picture: render it once.
  const int frames = params.march.y != 0.0f ? std::max(1, params.image.z) : 1;
  renderer.setTransferFunction(tf, params, threads);
  if (frames > 1) renderer.prepareForManyFrames(threads);
  Image image(params.image.x, params.image.y);
  RenderStats frame_stats;
  std::uint64_t samples = 0;
  for (int f = 0; f < frames; ++f) {
    renderer.addFrame(params, f, {0, 0, image.width, image.height}, image, threads, &frame_stats);
    samples += frame_stats.samples;
  }
  if (frames > 1)
    for (glm::vec4& pixel : image.pixels) pixel /= float(frames);
  if (stats) {
    stats->ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    stats->samples = samples;
    stats->threads = frame_stats.threads;
  }
  return image;
}

}  // namespace voxray
