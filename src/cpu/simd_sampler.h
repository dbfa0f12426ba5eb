#pragma once
// Vectorised trilinear sampling of a run of consecutive samples along one ray, with
// Highway and runtime dispatch: one binary uses SSE4, AVX2 or AVX-512, whichever the
// processor has. Same arithmetic, in the same order, as VoxelSampler::trilinear.
#include <cstddef>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "core/render_params.h"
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
  // 8-bit voxels only, optional: the volume again with each voxel beside its +y neighbour
  // (yPairs), so that one 32-bit gather reads a cell's whole face in x and y.
  const std::uint8_t* y_pairs = nullptr;
  // With the y-pair copy: MIP, MinIP, average and composite read its words (the value's and
  // the gradient's rows) lane by lane, by plain loads, instead of by 16-lane gathers, and
  // composite reads the TF entry by entry (SimdComposite::tf_rgba). The same numbers; faster
  // where gathers are slow (AMD EPYC, Zen 5: docs/RENDERING.md). makeSimdVolume sets it from
  // simdPrefersPlainLoads().
  bool plain_loads = false;
};

// The y-pair copy of an 8-bit volume with at least two voxels along x: two bytes a voxel,
// voxel (x, y, z) then voxel (x, min(y + 1, ny - 1), z), in the volume's order, and four bytes
// of padding, so that the 32-bit word at voxel (x, y, z) holds (x, y), (x, y + 1), (x + 1, y)
// and (x + 1, y + 1) of plane z. Trilinear samples then take two gathers where they took
// four (the x pairs of rows y and y + 1, at z and z + 1). Empty for other volumes, which
// sample from the volume itself. Built on every hardware thread.
struct YPairCopy {
  std::unique_ptr<std::uint8_t[]> bytes;  // not zeroed first: every byte is written once
  std::size_t byte_count = 0;
  std::size_t size() const { return byte_count; }
  bool empty() const { return byte_count == 0; }
  const std::uint8_t* data() const { return bytes.get(); }
};
// Built on `threads` threads (<= 0: every hardware thread). Empty where the volume and the copy
// together would exceed the memory budget (core/memory_budget.h).
YPairCopy yPairs(const Volume& volume, int threads = 0);

// Whether `volume` can use the vectorised path: uint8, uint16, int16 or float32 voxels,
// and few enough voxels for 32-bit gather offsets.
bool simdSupports(const Volume& volume);
// `y_pairs`: yPairs(volume) when the caller keeps it (it must outlive the SimdVolume), else
// null; an empty vector is the same as null.
SimdVolume makeSimdVolume(const Volume& volume, const YPairCopy* y_pairs = nullptr);

// out[i] = trilinear value at origin + t_i * direction (index space), where
// t_i = t0 + (float(first + i) + j) * step, for i in [0, count). count <= kSimdRunMax.
inline constexpr int kSimdRunMax = 64;
void sampleRun(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
               float step, int first, int count, float* out);

// Several rays side by side, one per lane (isosurface hits, a tile's at a time). Arrays hold
// `count` entries and are read in whole vectors: their length must be a multiple of
// kSimdBatchMultiple, the padding any finite numbers.
inline constexpr int kSimdBatchMultiple = 16;
struct RayBatch {
  const float *origin_x, *origin_y, *origin_z, *direction_x, *direction_y, *direction_z;  // index space
};
// t_hit[i] = the crossing of `iso` known to lie in (t_below[i], t_above[i]] along ray i,
// refined by `steps` bisection steps (the midpoint taken when its value is at or above iso, as
// the bracket's upper end), then the last bracket's midpoint: Marcher::bisect, one lane a ray.
void bisectCrossings(const SimdVolume& volume, const RayBatch& rays, int count, const float* t_below,
                     const float* t_above, float iso, int steps, float* t_hit);
// out[i] = trilinear value at (x[i], y[i], z[i]) (index space), i < count; the arrays padded
// as a RayBatch's.
void samplePoints(const SimdVolume& volume, const float* x, const float* y, const float* z, int count, float* out);

// The minimum, maximum and sum of samples [first, first + count) of the ray (as in
// sampleRun), folded into *lo, *hi and *sum (which hold the values so far: the run's minimum
// and maximum are taken with them, its sum added): MIP, MinIP and average in one pass. Either
// all three are given, or one of them (the others null): then only that one is folded, as each
// mode needs; other combinations are refused (VOXRAY_CHECK). Stops after the first sample at
// or above stop_hi or at or below stop_lo, whatever is folded; returns the number of samples
// folded. Samples that are not finite (NaN, ±Inf) are left out and counted in *skipped (when
// given).
int reduceRun(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
              float step, int first, int count, float stop_lo, float stop_hi, float* lo, float* hi, double* sum,
              int* skipped = nullptr);

// The isosurface search: the index i (from 0) of the first of samples [first, first + count)
// of the ray (as in sampleRun) whose value is finite and at or above `level`, or count when
// there is none. `cell_mask`: null, or the cell mask (cpu/cell_mask.h) of the values at or
// above level; vectors whose cells all have bit 0 are not interpolated.
int firstAtOrAbove(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
                   float step, int first, int count, float level, const std::uint8_t* cell_mask = nullptr);

// What the vectorised composite kernel needs besides the volume: the TF table (as baked,
// with the step's opacity correction applied) and the Blinn-Phong terms of DESIGN.md §5.
struct SimdComposite {
  // The table channel by channel (channelMajor): tf_size reds, then greens, blues, alphas
  // (straight RGB), so that a lookup's two entries lie side by side and come in one 64-bit read.
  const float* tf_channels = nullptr;
  // Optional: the same table entry by entry (RGBA, tf_size entries), which the composite
  // kernel reads with plain loads of two entries a lane (8-bit voxels, AVX-512 only); null: the
  // channels are gathered. The renderer gives it where the volume's plain_loads is set.
  const float* tf_rgba = nullptr;
  int tf_size = 0;
  float tf_lo = 0.0f, tf_scale = 1.0f;
  // The table cells [first, last] whose ends are not both transparent (the TF's alpha is
  // exactly 0 in every other cell): a sample outside them is skipped without a lookup.
  // Empty (first > last) when the TF is transparent everywhere.
  int tf_visible_first_cell = 0, tf_visible_last_cell = 1 << 30;
  bool shading = false, headlight = true;
  float threshold = 0.0f;                // shade samples at or above this value
  float gradient_h = 1.0f;               // central-difference offset, voxels
  float gradient_to_world[9] = {};       // column-major, index gradient -> world gradient
  float light_position[3] = {}, light_color[3] = {};
  float ambient = 0.0f, diffuse = 0.0f, specular = 0.0f, shininess = 0.0f;
  // Optional: the cell mask (cpu/cell_mask.h) of the values the TF can show. A sample whose
  // cell has bit 0 is transparent. Null: every vector is interpolated.
  const std::uint8_t* cell_mask = nullptr;
  // With a cell mask: false, a vector of consecutive samples after a transparent vector is
  // tested against the mask, and left out before it is interpolated where no lane's cell is in
  // it; true, each vector holds only samples whose cell is in the mask, in order, gathered from
  // the range ahead of the fetches (CompositeRaysOf). The second pays where the mask holds few of
  // the occupied bricks' cells (compactsByCellMask in cpu_renderer.cpp).
  bool compact = false;
};

// The `entries` RGBA entries of `rgba` (4 floats each) channel by channel, as
// SimdComposite::tf_channels reads them.
std::vector<float> channelMajor(const float* rgba, int entries);

// Composites samples [first, first + count) of the ray (as in sampleRun; world_origin and the
// unit world_direction the same ray in world space, for the light vectors) front to back
// onto color (premultiplied RGB) and *transmittance (T = 1 - alpha): each sample adds
// T · alpha · rgb and multiplies T by 1 - alpha, with the colour shaded where DESIGN.md §5
// shades it and alpha from the TF (already corrected for the step). Stops after the first
// sample that brings T to stop_transmittance (1 - early_exit) or below; returns the number
// of samples used. The gradient is the central difference f(p + h e_a) - f(p - h e_a);
// for h = 1 away from the border it comes from the 12 voxel rows around the cell (the same
// number: trilinear interpolation is linear and shift-invariant), otherwise from six
// trilinear samples.
int compositeRun(const SimdVolume& volume, const SimdComposite& terms, const float origin[3], const float direction[3],
                 const float world_origin[3], const float world_direction[3], float t0, float j, float step, int first,
                 int count, float stop_transmittance, float color[3], float* transmittance);
// The same for several runs of samples of a ray (`ranges` in order along it, samples [begin, end)
// of each) and for several rays, job by job, in one call: a call's set-up (~100 cycles) then comes
// once for all of them. Each job gives what one compositeRun call per range would, onto its
// colour and transmittance, and its `used` is set to the samples used in all (the sum of the
// ranges' lengths unless the ray stopped).
struct SampleRange {
  int begin = 0, end = 0;
};
struct CompositeJob {
  const float* origin = nullptr;  // the ray, as compositeRun's
  const float* direction = nullptr;
  const float* world_origin = nullptr;
  const float* world_direction = nullptr;
  float t0 = 0.0f, j = 0.5f;
  const SampleRange* ranges = nullptr;
  int range_count = 0;
  float* color = nullptr;  // premultiplied RGB, added to
  float* transmittance = nullptr;
  int used = 0;  // set: the samples used in all
};
void compositeRays(const SimdVolume& volume, const SimdComposite& terms, float step, float stop_transmittance,
                   CompositeJob* jobs, int job_count);

// The primary rays of pixels (x0 + i, y), i < count <= kPrimaryRayBatch, side by side: DESIGN.md
// §5's ray through the pixel centre (perspective or orthographic), in world and index space, and
// the interval [t0, t1] (t in world units) where it is inside the volume box [-0.5, n - 0.5] and
// every clip half-space (empty when t0 >= t1). The CPU renderer's only ray setup: a row of a
// tile at a time (one ray at a time, its divisions were 7 % of a brain isosurface frame).
inline constexpr int kPrimaryRayBatch = 16;
struct PrimaryRays {
  alignas(64) float origin[3][kPrimaryRayBatch];     // index space
  alignas(64) float direction[3][kPrimaryRayBatch];  // index space; its length is voxels per world unit
  alignas(64) float inverse_direction[3][kPrimaryRayBatch];
  alignas(64) float world_origin[3][kPrimaryRayBatch];
  alignas(64) float world_direction[3][kPrimaryRayBatch];  // unit length
  alignas(64) float t0[kPrimaryRayBatch];
  alignas(64) float t1[kPrimaryRayBatch];
};
void primaryRays(const RenderParams& params, int x0, int y, int count, PrimaryRays& rays);

// The bricks of the empty-space grid (core/empty_space.h) that the rays of a tile row cross,
// walked side by side, one ray a lane, by the renderer's 3D DDA (Marcher::nextBrickEntry: the
// same sums and ties, so the same bricks entered at the same t). MIP and MinIP read from it which
// stretches of a ray's bricks can pass its extreme as it was after the guess it took first;
// composite and isosurface, which stretches are occupied. One ray at a time, the walk's branch
// on the axis to cross is mispredicted at every few bricks; side by side, a step of all the rays
// is a few selects and one gather of their bricks' keys.
//
// The caller sets each ray's lane (its DDA start, `bar` and `walking`) and `started` = false,
// then calls walkBricks until no lane is walking. Each call fills up to kBrickWalkSlots slots a
// lane: slot s holds the brick that the ray is in after s steps (slot 0 of the first call: the
// brick it starts in, entered at -infinity). A step at which the grid ends on one axis enters
// no brick; its slot repeats the one before. A lane stops walking where the ray's next brick
// would be entered at or past t1; the brick of its last slot then extends to +infinity.
inline constexpr int kBrickWalkSlots = 64;
struct BrickWalk {
  static constexpr int kLanes = kPrimaryRayBatch;
  // Per lane: the DDA's state, as Marcher::ddaStart sets it, kept from call to call.
  alignas(64) float next[3][kLanes];          // t of the next boundary on each axis
  alignas(64) float delta[3][kLanes];         // t between boundaries on each axis
  alignas(64) std::int32_t left[3][kLanes];   // bricks left before the grid ends on each axis
  alignas(64) std::int32_t index_step[3][kLanes];
  alignas(64) std::int32_t index[kLanes];     // of the current brick
  alignas(64) float entry[kLanes];            // where the ray entered it (-infinity: the first)
  alignas(64) float t1[kLanes];
  alignas(64) float bar[kLanes];              // a brick passes where its key > bar
  alignas(64) std::int32_t walking[kLanes];   // nonzero while the lane has bricks left to walk
  bool started = false;
  // Filled by each call.
  alignas(64) float t_entry[kBrickWalkSlots][kLanes];  // where the ray enters slot s's brick
  alignas(64) float key[kBrickWalkSlots][kLanes];      // that brick's key
  alignas(64) std::uint64_t passes[kLanes];  // bit s: slot s's key > bar
  alignas(64) std::int32_t slots[kLanes];    // slots filled
};
// `keys`: the key of brick b at keys[b << key_shift] (for MIP a brick's maximum, BrickGrid::range's
// y with key_shift 1; for MinIP, with `negate`, minus its minimum; for composite and isosurface
// its occupancy, 1 or 0). Walks lanes [0, count).
void walkBricks(const float* keys, int key_shift, bool negate, BrickWalk& walk, int count);

// Blinn-Phong for isosurface hits, one a lane (the composite kernel's shading, DESIGN.md §5):
// red/green/blue[i] (the surface's colour on entry) shaded at the hit t_hit[i] of world ray i
// (world_rays: origins and unit directions in world space), from the central differences
// (dx, dy, dz)[i] in index space. The terms' TF fields are not read. Arrays padded as a
// RayBatch's.
void shadeHits(const SimdComposite& terms, const RayBatch& world_rays, const float* t_hit, const float* dx,
               const float* dy, const float* dz, int count, float* red, float* green, float* blue);

// The instruction set the dispatcher picked, for --stats and the benchmark.
const char* simdTargetName();
// Whether the kernels should read by plain loads rather than gathers (SimdVolume::plain_loads):
// an AMD processor with the 16-lane (AVX-512) kernels, whose gathers are microcoded and slower
// than as many loads.
bool simdPrefersPlainLoads();

// For tests: runs `body` once with the dispatcher forced to each instruction set this
// processor supports (e.g. AVX-512, AVX2, SSE4), then restores the normal choice.
void forEachSimdTarget(const std::function<void(const char* target)>& body);
// For the benchmark's ablation (bench/ablation.py): dispatches to the named instruction set
// alone from now on (one of simdTargetNames(): those compiled that this processor supports,
// best first, e.g. AVX3, AVX2, SSE4, SSSE3, SCALAR), or with "" to the normal choice again;
// false, and no change, for another name.
bool forceSimdTarget(const std::string& name);
std::vector<std::string> simdTargetNames();

}  // namespace voxray
