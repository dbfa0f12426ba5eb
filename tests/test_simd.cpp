// The vectorised sampler must give the scalar sampler's values at the same positions.
#include <gtest/gtest.h>

#include <tuple>

#include <algorithm>
#include <cmath>
#include <cstring>
#include <limits>
#include <random>

#include "core/memory_budget.h"
#include "cpu/cell_mask.h"
#include "cpu/sampler.h"
#include "cpu/simd_sampler.h"
#include "core/image.h"
#include "test_support.h"

using namespace voxray;
using voxray::test::render;

namespace {

template <typename T>
Volume randomVolume(std::array<std::int64_t, 3> dims, std::mt19937& rng) {
  Volume v = makeVolume(dims, scalarTypeOf<T>());
  std::uniform_real_distribution<double> u(-30000.0, 30000.0);
  for (std::int64_t n = 0; n < v.voxelCount(); ++n) {
    double x = u(rng);
    if constexpr (std::is_unsigned_v<T>) x = std::abs(x);
    if constexpr (sizeof(T) == 1) x = std::fmod(std::abs(x), 256.0);
    v.voxels<T>()[n] = T(x);
  }
  computeRange(v);
  return v;
}

template <typename T>
void compareAlongRandomRays(std::array<std::int64_t, 3> dims) {
  std::mt19937 rng(11);
  Volume v = randomVolume<T>(dims, rng);
  ASSERT_TRUE(simdSupports(v));
  SimdVolume sv = makeSimdVolume(v);
  VoxelSampler<T> scalar(v);
  std::uniform_real_distribution<float> pos(-2.0f, float(std::max({dims[0], dims[1], dims[2]})) + 2.0f);
  std::uniform_real_distribution<float> dir(-1.0f, 1.0f);
  for (int ray = 0; ray < 200; ++ray) {
    float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
    const float t0 = 0.25f, j = 0.37f, step = 0.6f;
    const int first = ray % 5, count = 1 + ray % kSimdRunMax;
    float out[kSimdRunMax];
    sampleRun(sv, o, d, t0, j, step, first, count, out);
    float lo = std::numeric_limits<float>::infinity(), hi = -lo;
    double sum = 0.0;
    for (int i = 0; i < count; ++i) {
      float t = t0 + (float(first + i) + j) * step;
      glm::vec3 p = glm::vec3(o[0], o[1], o[2]) + t * glm::vec3(d[0], d[1], d[2]);
      float expected = scalar.trilinear(p);
      ASSERT_NEAR(out[i], expected, 1e-3f * std::max(1.0f, std::abs(expected)))
          << scalarTypeName(v.type) << " ray " << ray << " sample " << i;
      lo = std::min(lo, out[i]);
      hi = std::max(hi, out[i]);
      sum += out[i];
    }
    // The reduction kernel (MIP, MinIP, average) over the same run.
    float run_lo = std::numeric_limits<float>::infinity(), run_hi = -run_lo;
    double run_sum = 0.0;
    const float inf = std::numeric_limits<float>::infinity();
    EXPECT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, &run_lo, &run_hi, &run_sum), count);
    ASSERT_EQ(run_lo, lo) << scalarTypeName(v.type) << " ray " << ray;
    ASSERT_EQ(run_hi, hi) << scalarTypeName(v.type) << " ray " << ray;
    ASSERT_NEAR(run_sum, sum, 1e-5 * count * std::max(std::abs(lo), std::abs(hi)) + 1e-6);
    // Each fold on its own (as MIP, MinIP and average ask for them) gives the same number.
    float only_lo = inf, only_hi = -inf;
    double only_sum = 0.0;
    EXPECT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, &only_lo, nullptr, nullptr), count);
    EXPECT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, nullptr, &only_hi, nullptr), count);
    EXPECT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, nullptr, nullptr, &only_sum), count);
    ASSERT_EQ(only_lo, run_lo) << scalarTypeName(v.type) << " ray " << ray;
    ASSERT_EQ(only_hi, run_hi) << scalarTypeName(v.type) << " ray " << ray;
    ASSERT_EQ(only_sum, run_sum) << scalarTypeName(v.type) << " ray " << ray;
    // ... and each takes the values so far with it, as a ray's runs follow one another: from a
    // minimum and maximum inside the run's range (the run's extremes win) and outside it (they
    // stay), and a sum so far (the run's is added).
    const float middle = out[count / 2];
    for (float before : {middle, lo - 1.0f, hi + 1.0f}) {
      float carried_lo = before, carried_hi = before;
      reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, &carried_lo, nullptr, nullptr);
      reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, nullptr, &carried_hi, nullptr);
      ASSERT_EQ(carried_lo, std::min(before, run_lo)) << scalarTypeName(v.type) << " ray " << ray;
      ASSERT_EQ(carried_hi, std::max(before, run_hi)) << scalarTypeName(v.type) << " ray " << ray;
    }
    double carried_sum = 1000.0;
    reduceRun(sv, o, d, t0, j, step, first, count, -inf, inf, nullptr, nullptr, &carried_sum);
    ASSERT_EQ(carried_sum, 1000.0 + run_sum) << scalarTypeName(v.type) << " ray " << ray;
    // Stopping at a maximum (MIP at the volume's maximum): up to and including the first
    // sample at or above it.
    const float stop = out[count / 2];
    int expected_folded = 1 + int(std::find_if(out, out + count, [&](float x) { return x >= stop; }) - out);
    float stop_lo = inf, stop_hi = -inf;
    double stop_sum = 0.0;
    ASSERT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, stop, &stop_lo, &stop_hi, &stop_sum),
              expected_folded);
    ASSERT_EQ(stop_hi, *std::max_element(out, out + expected_folded));
    float stop_only_hi = -inf;
    ASSERT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, stop, nullptr, &stop_only_hi, nullptr), expected_folded);
    ASSERT_EQ(stop_only_hi, stop_hi);
    // Stopping at a minimum (MinIP at the volume's minimum), the minimum alone.
    const int expected_folded_lo = 1 + int(std::find_if(out, out + count, [&](float x) { return x <= stop; }) - out);
    float stop_only_lo = inf;
    ASSERT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, stop, inf, &stop_only_lo, nullptr, nullptr), expected_folded_lo);
    ASSERT_EQ(stop_only_lo, *std::min_element(out, out + expected_folded_lo));
  }
}

}  // namespace

// Every test here runs once per instruction set the processor has (AVX-512, AVX2, SSE4...).
TEST(Simd, MatchesTheScalarSamplerOnEverySupportedType) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    compareAlongRandomRays<std::uint8_t>({13, 9, 7});
    compareAlongRandomRays<std::uint16_t>({13, 9, 7});
    compareAlongRandomRays<std::int16_t>({13, 9, 7});
    compareAlongRandomRays<float>({13, 9, 7});
  });
}

TEST(Simd, HandlesOneVoxelAxesAndTinyVolumes) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    compareAlongRandomRays<std::uint8_t>({5, 1, 3});
    compareAlongRandomRays<std::uint8_t>({4, 1, 1});  // 4 bytes: the smallest it takes
    compareAlongRandomRays<std::int16_t>({1, 2, 2});
  });
}

TEST(Simd, ReportsItsTarget) {
  std::string name = simdTargetName();
  EXPECT_FALSE(name.empty());
  std::printf("  SIMD target: %s\n", name.c_str());
  Volume tiny = makeVolume({1, 1, 3}, ScalarType::u8);
  EXPECT_FALSE(simdSupports(tiny)) << "fewer than 4 bytes: the scalar path";
  EXPECT_FALSE(simdSupports(makeVolume({4, 4, 4}, ScalarType::f64)));
}

// The ablation's switch (bench/ablation.py): each target by its name, then the normal choice.
TEST(Simd, DispatchesToANamedTargetAndBack) {
  const std::vector<std::string> names = simdTargetNames();
  ASSERT_FALSE(names.empty());
  EXPECT_EQ(names.front(), simdTargetName()) << "the best one is the normal choice";
  for (const std::string& name : names) {
    ASSERT_TRUE(forceSimdTarget(name));
    EXPECT_EQ(name, simdTargetName());
  }
  EXPECT_FALSE(forceSimdTarget("no such target"));
  EXPECT_EQ(names.back(), simdTargetName()) << "an unknown name changes nothing";
  ASSERT_TRUE(forceSimdTarget(""));
  EXPECT_EQ(names.front(), simdTargetName());
}

namespace {

// A smooth field with gradients in every direction, stored as T, and the same values as
// `Wide` (a type the vectorised path does not take, so the scalar marcher renders it).
template <typename T, typename Wide>
std::pair<Volume, Volume> smoothPair(std::array<std::int64_t, 3> dims, double amplitude) {
  Volume fast = makeVolume(dims, scalarTypeOf<T>()), scalar = makeVolume(dims, scalarTypeOf<Wide>());
  std::int64_t n = 0;
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i, ++n) {
        double f = 0.5 + 0.25 * std::sin(0.45 * i + 0.2 * j) + 0.25 * std::cos(0.3 * k - 0.35 * j + 0.1 * i);
        T value = T(std::is_floating_point_v<T> ? f * amplitude : std::round(f * amplitude));
        fast.voxels<T>()[n] = value;
        scalar.voxels<Wide>()[n] = Wide(value);
      }
  computeRange(fast);
  computeRange(scalar);
  return {std::move(fast), std::move(scalar)};
}

// smoothPair, checked to take the vectorised kernel (fast) and the scalar marcher (scalar).
template <typename T, typename Wide>
void kernelAndScalarPair(std::array<std::int64_t, 3> dims, double amplitude, Volume& fast, Volume& scalar) {
  std::tie(fast, scalar) = smoothPair<T, Wide>(dims, amplitude);
  ASSERT_TRUE(simdSupports(fast));
  ASSERT_FALSE(simdSupports(scalar));
}

// A 64² view without jitter, z up.
Scene smallView(glm::dvec3 position, glm::dvec3 target, double step) {
  Scene s;
  s.image.width = s.image.height = 64;
  s.camera.position = position;
  s.camera.target = target;
  s.camera.up = {0.0, 0.0, 1.0};
  s.render.jitter = false;
  s.render.step = step;
  return s;
}

template <typename T, typename Wide>
void compositeKernelMatchesTheScalarMarcher(double amplitude) {
  Volume fast, scalar;
  ASSERT_NO_FATAL_FAILURE((kernelAndScalarPair<T, Wide>({23, 19, 17}, amplitude, fast, scalar)));
  Scene s = smallView({60.0, -40.0, 35.0}, {11.0, 9.0, 8.0}, 0.4);
  s.tf.range = glm::dvec2(fast.range[0], fast.range[1]);
  s.tf.opacity_points = {{fast.range[0], 0.0}, {fast.range[1], 0.35}};
  s.tf.color_points = {{fast.range[0], 0.2, 0.4, 1.0}, {fast.range[1], 1.0, 0.8, 0.3}};
  s.shading.enabled = true;
  s.shading.specular = 0.4;
  s.shading.threshold = fast.range[0] + 0.3 * (fast.range[1] - fast.range[0]);
  const double middle = 0.5 * (fast.range[0] + fast.range[1]);
  // h = 1 takes the 12-row gradient inside and six samples near the border; h = 0.6
  // always six samples. Headlight and a point light. A whole shininess takes the power
  // by squaring, another exp(e log x). The second TF is transparent below the middle
  // of the range, where the kernel skips the table lookups.
  for (double h : {1.0, 0.6})
    for (bool headlight : {true, false})
      for (double shininess : {12.0, 12.5})
        for (bool lower_half_transparent : {false, true}) {
          s.shading.gradient_h = h;
          s.shading.shininess = shininess;
          s.light.headlight = headlight;
          s.light.position = glm::dvec3(-30.0, 10.0, 40.0);
          s.tf.opacity_points = {{fast.range[0], 0.0}, {fast.range[1], 0.35}};
          if (lower_half_transparent) s.tf.opacity_points = {{fast.range[0], 0.0}, {middle, 0.0}, {fast.range[1], 0.5}};
          double db = psnr(toRgba8(render(fast, s)), toRgba8(render(scalar, s)));
          EXPECT_GE(db, 60.0) << scalarTypeName(fast.type) << " h " << h << " headlight " << headlight
                              << " shininess " << shininess << " lower half transparent " << lower_half_transparent;
        }
}

// The isosurface search through the vectorised runs finds the crossings the scalar
// marcher finds (the same samples, then the same bisection and shading).
template <typename T, typename Wide>
void isosurfaceSearchMatchesTheScalarMarcher(double amplitude) {
  Volume fast, scalar;
  ASSERT_NO_FATAL_FAILURE((kernelAndScalarPair<T, Wide>({29, 23, 19}, amplitude, fast, scalar)));
  Scene s = smallView({70.0, -45.0, 40.0}, {14.0, 11.0, 9.0}, 0.5);
  s.render.mode = RenderMode::isosurface;
  s.shading.enabled = true;
  for (double share : {0.3, 0.55, 0.8}) {
    s.render.iso_value = fast.range[0] + share * (fast.range[1] - fast.range[0]);
    Image a = render(fast, s), b = render(scalar, s);
    int hits = 0;
    for (const glm::vec4& p : a.pixels) hits += p.a > 0.5f;
    EXPECT_GT(hits, 100) << "the surface at " << share << " of the range is in view";
    EXPECT_GE(psnr(toRgba8(a), toRgba8(b)), 50.0) << scalarTypeName(fast.type) << " iso at " << share;
  }
}

}  // namespace

TEST(Simd, IsosurfaceSearchMatchesTheScalarMarcher) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    isosurfaceSearchMatchesTheScalarMarcher<std::uint8_t, std::int32_t>(255.0);
    isosurfaceSearchMatchesTheScalarMarcher<std::int16_t, std::int32_t>(-3000.0);
    isosurfaceSearchMatchesTheScalarMarcher<float, double>(7.5);
  });
}

TEST(Simd, CompositeKernelMatchesTheScalarMarcher) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    std::printf("  %s\n", target);
    compositeKernelMatchesTheScalarMarcher<std::uint8_t, std::int32_t>(255.0);
    compositeKernelMatchesTheScalarMarcher<std::uint16_t, std::int32_t>(4000.0);
    compositeKernelMatchesTheScalarMarcher<std::int16_t, std::int32_t>(-3000.0);
    compositeKernelMatchesTheScalarMarcher<float, double>(7.5);
  });
}

namespace {

// One picture from a fresh renderer prepared for many frames (the y-pair copy of an 8-bit
// volume).
Image renderPrepared(const Volume& v, const RenderParams& params, const TransferTable& table) {
  CpuRenderer renderer(v);
  renderer.prepareForManyFrames();
  return renderCpu(renderer, params, table);
}
// Pixels that are not the black background.
int litPixels(const Image& image) {
  int lit = 0;
  for (const glm::vec4& p : image.pixels) lit += p.r + p.g + p.b > 0.05f;
  return lit;
}

// The y-pair copy of an 8-bit volume must give every kernel exactly the numbers the volume
// gives: the same voxels, lerped in the same order.
// Composite terms for the kernel tests: `channels` (channelMajor of a 256-entry table), shading
// from `threshold` up with h = 1, a white headlight, the gradient in index space.
SimdComposite shadedTerms(const std::vector<float>& channels, float threshold) {
  SimdComposite terms;
  terms.tf_channels = channels.data();
  terms.tf_size = 256;
  terms.tf_visible_first_cell = 0, terms.tf_visible_last_cell = 254;
  terms.shading = true;
  terms.threshold = threshold;
  terms.gradient_h = 1.0f;
  for (int c = 0; c < 3; ++c) terms.gradient_to_world[4 * c] = 1.0f;
  terms.light_color[0] = terms.light_color[1] = terms.light_color[2] = 1.0f;
  terms.ambient = 0.2f, terms.diffuse = 0.7f, terms.specular = 0.3f, terms.shininess = 20.0f;
  return terms;
}

void yPairsMatchTheVolume(std::array<std::int64_t, 3> dims) {
  std::mt19937 rng(5);
  Volume v = randomVolume<std::uint8_t>(dims, rng);
  const YPairCopy pairs = yPairs(v);
  ASSERT_EQ(pairs.size(), 2 * v.data.size() + 4);
  const YPairCopy on_one_thread = yPairs(v, 1);  // --threads 1: the same bytes
  ASSERT_EQ(on_one_thread.size(), pairs.size());
  EXPECT_EQ(std::memcmp(on_one_thread.data(), pairs.data(), pairs.size()), 0);
  SimdVolume plain = makeSimdVolume(v), paired = makeSimdVolume(v, &pairs);
  ASSERT_EQ(plain.y_pairs, nullptr);
  ASSERT_EQ(paired.y_pairs, pairs.data());
  EXPECT_EQ(paired.plain_loads, simdPrefersPlainLoads());
  EXPECT_FALSE(plain.plain_loads) << "plain loads read the y-pair copy only";
  // The copy read by gathers (`paired`) and by plain loads with the TF entry by entry
  // (`loaded`), whichever this processor prefers: the same numbers.
  paired.plain_loads = false;
  SimdVolume loaded = paired;
  loaded.plain_loads = true;
  // A TF that shows every value, shaded from a third of the range up, with a headlight.
  std::vector<float> table(4 * 256);
  for (int e = 0; e < 256; ++e) {
    const float x = float(e) / 255.0f;
    table[4 * e + 0] = x, table[4 * e + 1] = 1.0f - x, table[4 * e + 2] = 0.5f, table[4 * e + 3] = 0.02f + 0.1f * x;
  }
  const std::vector<float> channels = channelMajor(table.data(), 256);
  SimdComposite terms = shadedTerms(channels, 80.0f);
  std::uniform_real_distribution<float> pos(-1.0f, float(std::max({dims[0], dims[1], dims[2]})) + 1.0f);
  std::uniform_real_distribution<float> dir(-1.0f, 1.0f);
  const float inf = std::numeric_limits<float>::infinity();
  for (int ray = 0; ray < 300; ++ray) {
    float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
    const float t0 = 0.1f, j = 0.61f, step = 0.35f;
    const int first = ray % 7, count = 1 + ray % kSimdRunMax;
    SimdComposite by_entry = terms;
    by_entry.tf_rgba = table.data();
    const SimdVolume* reads[3] = {&plain, &paired, &loaded};
    const SimdComposite* tfs[3] = {&terms, &terms, &by_entry};
    float a[3][kSimdRunMax], lo[3], hi[3], color[3][3], transmittance[3];
    double sum[3];
    int used[3];
    for (int r = 0; r < 3; ++r) {
      sampleRun(*reads[r], o, d, t0, j, step, first, count, a[r]);
      lo[r] = inf, hi[r] = -inf, sum[r] = 0.0;
      reduceRun(*reads[r], o, d, t0, j, step, first, count, -inf, inf, &lo[r], &hi[r], &sum[r]);
      color[r][0] = color[r][1] = color[r][2] = 0.0f, transmittance[r] = 1.0f;
      used[r] = compositeRun(*reads[r], *tfs[r], o, d, o, d, t0, j, step, first, count, 0.05f, color[r], &transmittance[r]);
    }
    for (int r = 1; r < 3; ++r) {
      SCOPED_TRACE(r == 1 ? "y-pair copy by gathers" : "y-pair copy by plain loads, TF entry by entry");
      for (int i = 0; i < count; ++i) ASSERT_EQ(a[0][i], a[r][i]) << "ray " << ray << " sample " << i;
      ASSERT_EQ(lo[0], lo[r]);
      ASSERT_EQ(hi[0], hi[r]);
      ASSERT_EQ(sum[0], sum[r]);
      ASSERT_EQ(used[0], used[r]) << "ray " << ray;
      ASSERT_EQ(transmittance[0], transmittance[r]) << "ray " << ray;
      for (int c = 0; c < 3; ++c) ASSERT_EQ(color[0][c], color[r][c]) << "ray " << ray << " channel " << c;
    }
  }
}

}  // namespace

// The composite kernel's TF lookup, in closed form: in a volume of one value every sample is
// that value, so one sample from T = 1 gives alpha · rgb and T = 1 - alpha, with rgba the lerp
// of the table's entries c and c + 1 at the value's table coordinate c + f. The entries are
// random, so a lookup of the wrong pair, or the right pair the wrong way round, misses.
TEST(Simd, CompositeKernelLerpsTheTransferFunctionsTwoEntries) {
  forEachSimdTarget([](const char* target) {
    std::mt19937 rng(23);
    std::uniform_real_distribution<float> channel(0.0f, 1.0f), opacity(0.1f, 0.9f);
    std::vector<float> table(4 * 256);
    for (int e = 0; e < 256; ++e)
      for (int c = 0; c < 4; ++c) table[4 * e + c] = c == 3 ? opacity(rng) : channel(rng);
    const std::vector<float> channels = channelMajor(table.data(), 256);
    for (float value : {100.0f, 3.0f, 250.0f}) {
      Volume v = makeVolume({9, 7, 6}, ScalarType::u8);
      std::fill(v.data.begin(), v.data.end(), std::byte(std::uint8_t(value)));
      computeRange(v);
      const SimdVolume sv = makeSimdVolume(v);
      SimdComposite terms;
      terms.tf_channels = channels.data();
      terms.tf_size = 256;
      terms.tf_lo = -0.5f, terms.tf_scale = 0.9f;  // value 100 at table coordinate 90.45
      terms.tf_visible_first_cell = 0, terms.tf_visible_last_cell = 254;
      const float x = (value - terms.tf_lo) * terms.tf_scale;
      const int cell = int(x);
      const float f = x - float(cell);
      float expected[4];
      for (int c = 0; c < 4; ++c) expected[c] = table[4 * cell + c] + (table[4 * (cell + 1) + c] - table[4 * cell + c]) * f;
      const float o[3] = {1.0f, 3.0f, 2.5f}, d[3] = {1.0f, 0.0f, 0.0f};
      float color[3] = {0.0f, 0.0f, 0.0f}, transmittance = 1.0f;
      ASSERT_EQ(compositeRun(sv, terms, o, d, o, d, 0.0f, 0.5f, 0.5f, 0, 1, 0.0f, color, &transmittance), 1);
      EXPECT_NEAR(transmittance, 1.0f - expected[3], 1e-6f) << target << " value " << value;
      for (int c = 0; c < 3; ++c) EXPECT_NEAR(color[c], expected[3] * expected[c], 1e-6f) << target << " channel " << c;
    }
  });
}

// The batched ray setup against DESIGN.md §5's formulas in double precision: the pixel centre's
// ray (perspective and orthographic), its index-space form, and the interval inside the volume
// box and a clip half-space, on every SIMD target, for an odd width (a partial batch) and rays
// that miss the box.
TEST(Simd, PrimaryRaysAreTheCamerasRaysThroughThePixelCentres) {
  Volume v = makeVolume({40, 30, 20}, ScalarType::u8);
  v.spacing = {0.5, 1.0, 2.0};
  for (Projection projection : {Projection::perspective, Projection::orthographic}) {
    Scene s;
    s.camera.projection = projection;
    s.camera.position = glm::dvec3(35.0, -20.0, 60.0);
    s.camera.target = glm::dvec3(10.0, 15.0, 20.0);
    s.camera.up = glm::dvec3(0.0, 0.0, 1.0);
    s.camera.fov_deg = 40.0;
    s.camera.ortho_height = 70.0;
    s.image.width = 37, s.image.height = 23;
    // Kept where 2 < 0.3 x + y - 0.2 z < 12 (mm): rays enter the slab through one plane and leave
    // it through the other.
    s.clip.planes = {{0.3, 1.0, -0.2, -12.0}, {-0.3, -1.0, 0.2, 2.0}};
    s.clip.space = ClipSpace::world;
    const RenderParams p = makeRenderParams(s, v);
    ASSERT_EQ(p.mode.z, 2);
    const glm::dmat4 index_from_world(p.indexFromWorld);
    int hits = 0, misses = 0;
    forEachSimdTarget([&](const char* target) {
      PrimaryRays rays;
      for (int y = 0; y < p.image.y; ++y)
        for (int x0 = 0; x0 < p.image.x; x0 += kPrimaryRayBatch) {
          const int count = std::min(kPrimaryRayBatch, p.image.x - x0);
          primaryRays(p, x0, y, count, rays);
          for (int i = 0; i < count; ++i) {
            const double u = (x0 + i + 0.5) / p.image.x * 2.0 - 1.0, w = 1.0 - (y + 0.5) / p.image.y * 2.0;
            const glm::dvec3 forward(p.cameraForward), right(p.cameraRight), up(p.cameraUp);
            glm::dvec3 origin(p.cameraPosition), direction = forward;
            if (projection == Projection::perspective)
              direction = glm::normalize(forward + u * p.cameraForward.w * p.cameraRight.w * right + w * p.cameraForward.w * up);
            else
              origin += u * p.cameraUp.w * p.cameraRight.w * 0.5 * right + w * p.cameraUp.w * 0.5 * up;
            const glm::dvec3 o(index_from_world * glm::dvec4(origin, 1.0)), d(glm::dmat3(index_from_world) * direction);
            double t0 = 0.0, t1 = std::numeric_limits<double>::infinity();
            for (int a = 0; a < 3; ++a) {
              const double ta = (-0.5 - o[a]) / d[a], tb = (p.dims[a] - 0.5 - o[a]) / d[a];
              t0 = std::max(t0, std::min(ta, tb)), t1 = std::min(t1, std::max(ta, tb));
            }
            for (int k = 0; k < p.mode.z; ++k) {
              const glm::dvec4 plane(p.clipPlanes[k]);
              const double at_origin = glm::dot(glm::dvec3(plane), o) + plane.w, slope = glm::dot(glm::dvec3(plane), d);
              if (slope > 0.0) t1 = std::min(t1, -at_origin / slope);
              if (slope < 0.0) t0 = std::max(t0, -at_origin / slope);
            }
            const auto near = [](double a, double b) { return std::abs(a - b) <= 1e-5 * std::max(1.0, std::abs(b)); };
            for (int c = 0; c < 3; ++c) {
              ASSERT_TRUE(near(rays.world_origin[c][i], origin[c])) << target << " pixel " << x0 + i << "," << y;
              ASSERT_TRUE(near(rays.world_direction[c][i], direction[c])) << target << " pixel " << x0 + i << "," << y;
              ASSERT_TRUE(near(rays.origin[c][i], o[c])) << target << " pixel " << x0 + i << "," << y;
              ASSERT_TRUE(near(rays.direction[c][i], d[c])) << target << " pixel " << x0 + i << "," << y;
              ASSERT_TRUE(near(rays.inverse_direction[c][i], 1.0 / rays.direction[c][i])) << target << " pixel " << x0 + i << "," << y;
            }
            const bool inside = t0 < t1;
            ASSERT_EQ(rays.t0[i] < rays.t1[i], inside) << target << " pixel " << x0 + i << "," << y;
            if (inside) {
              ASSERT_TRUE(near(rays.t0[i], t0) && near(rays.t1[i], t1)) << target << " pixel " << x0 + i << "," << y;
              ++hits;
            } else {
              ++misses;
            }
          }
        }
    });
    EXPECT_GT(hits, 100) << "the box and the clip plane must leave rays inside";
    EXPECT_GT(misses, 10) << "some rays must miss the box or be clipped away";
  }
}

// A ray's ranges composited by one compositeRun call each, up to the one it stops in (which
// is returned as stopped_in, or -1): the samples used.
int compositeRangesOneByOne(const SimdVolume& sv, const SimdComposite& terms, const float o[3], const float d[3], float t0,
                            float j, float step, const std::vector<SampleRange>& ranges, float stop, float color[3],
                            float* transmittance, int& stopped_in) {
  int used_all = 0;
  stopped_in = -1;
  for (std::size_t r = 0; r < ranges.size(); ++r) {
    const int count = ranges[r].end - ranges[r].begin;
    const int used = compositeRun(sv, terms, o, d, o, d, t0, j, step, ranges[r].begin, count, stop, color, transmittance);
    used_all += used;
    if (used < count || *transmittance <= stop) {
      stopped_in = int(r);
      break;
    }
  }
  return used_all;
}

// A compositeRays job for the ray o + t·d (the same ray in world space), its samples `ranges`,
// adding to color and transmittance.
CompositeJob rayJob(const float o[3], const float d[3], float t0, float j, const std::vector<SampleRange>& ranges, float color[3],
                    float* transmittance) {
  CompositeJob job;
  job.origin = o, job.direction = d, job.world_origin = o, job.world_direction = d, job.t0 = t0, job.j = j;
  job.ranges = ranges.data(), job.range_count = int(ranges.size()), job.color = color, job.transmittance = transmittance;
  return job;
}

// Several runs of a ray's samples in one call (one compositeRays job, as the renderer gathers a ray's
// occupied stretches) against one compositeRun call per run: the same samples used, the same
// transmittance, the same colour to rounding (summed once instead of once a run). Runs with gaps
// between them: a kernel that ran on through a gap, left a run out or went on past an opaque
// point would give another transmittance.
// Then the rays in groups of up to 16 in one compositeRays call each, as the renderer makes them:
// each ray's numbers exactly as its own call gave them (a kernel that carried a ray's colour sums
// or stop into the next ray, or left the rays after a stopped one out, would not).
void rangesCompositeAsOneCallEach(const SimdVolume& sv, const SimdComposite& terms, std::array<std::int64_t, 3> dims) {
  struct Ray {
    float o[3], d[3];
    std::vector<SampleRange> ranges;
    float stop;
    float color[3];
    float transmittance;
    int used;
  };
  std::vector<Ray> rays;
  const float t0 = 0.1f, j = 0.37f, step = 0.3f;
  std::mt19937 rng(17);
  std::uniform_real_distribution<float> pos(-1.0f, float(std::max({dims[0], dims[1], dims[2]})) + 1.0f);
  std::uniform_real_distribution<float> dir(-1.0f, 1.0f);
  std::uniform_int_distribution<int> length(0, 40), gap(1, 9), range_count(1, 5);
  int stopped_in_a_later_range = 0, ran_through = 0;
  for (int ray = 0; ray < 300; ++ray) {
    const float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
    const float stop = ray % 4 < 2 ? 0.3f : 0.0f;  // half the rays can stop early
    std::vector<SampleRange> ranges(std::size_t(ray % 23 == 0 ? 0 : range_count(rng)));
    int begin = ray % 5;
    for (SampleRange& r : ranges) r.begin = begin, r.end = begin + length(rng), begin = r.end + gap(rng);
    float one_by_one[3] = {0, 0, 0}, t_one = 1.0f;
    int stopped_in = -1;
    const int used_one = compositeRangesOneByOne(sv, terms, o, d, t0, j, step, ranges, stop, one_by_one, &t_one, stopped_in);
    float together[3] = {0, 0, 0}, t_together = 1.0f;
    CompositeJob job = rayJob(o, d, t0, j, ranges, together, &t_together);
    compositeRays(sv, terms, step, stop, &job, 1);
    const int used_together = job.used;
    ASSERT_EQ(used_together, used_one) << "ray " << ray;
    ASSERT_EQ(t_together, t_one) << "ray " << ray;
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(together[c], one_by_one[c], 1e-5f) << "ray " << ray << " channel " << c;
    stopped_in_a_later_range += stopped_in > 0;
    ran_through += stopped_in < 0 && t_one < 1.0f;
    rays.push_back({{o[0], o[1], o[2]}, {d[0], d[1], d[2]}, ranges, stop, {together[0], together[1], together[2]}, t_together, used_together});
  }
  EXPECT_GT(stopped_in_a_later_range, 5) << "rays must stop in a run after their first";
  EXPECT_GT(ran_through, 5) << "rays must composite all their runs";
  // The groups: rays of one stop transmittance (a call has one), 1 to 16 of them.
  for (float stop : {0.3f, 0.0f}) {
    std::vector<const Ray*> same_stop;
    for (const Ray& r : rays)
      if (r.stop == stop) same_stop.push_back(&r);
    for (std::size_t at = 0, size = 1; at < same_stop.size(); at += size, size = size % 16 + 1) {
      const std::size_t n = std::min(size, same_stop.size() - at);
      std::vector<CompositeJob> jobs(n);
      std::vector<std::array<float, 3>> color(n, {0.0f, 0.0f, 0.0f});
      std::vector<float> transmittance(n, 1.0f);
      for (std::size_t k = 0; k < n; ++k) {
        const Ray& r = *same_stop[at + k];
        jobs[k] = rayJob(r.o, r.d, t0, j, r.ranges, color[k].data(), &transmittance[k]);
        jobs[k].used = -1;
      }
      compositeRays(sv, terms, step, stop, jobs.data(), int(n));
      for (std::size_t k = 0; k < n; ++k) {
        const Ray& r = *same_stop[at + k];
        ASSERT_EQ(jobs[k].used, r.used) << "group of " << n << " ray " << k;
        ASSERT_EQ(transmittance[k], r.transmittance) << "group of " << n << " ray " << k;
        for (int c = 0; c < 3; ++c) ASSERT_EQ(color[k][c], r.color[c]) << "group of " << n << " ray " << k << " channel " << c;
      }
    }
  }
}

TEST(Simd, RangesCompositeInOneCallAsInOneCallEach) {
  std::mt19937 rng(3);
  const std::array<std::int64_t, 3> dims{30, 26, 22};
  Volume v = randomVolume<std::uint8_t>(dims, rng);
  const YPairCopy pairs = yPairs(v);
  std::vector<float> table(4 * 256);
  for (int e = 0; e < 256; ++e) {
    const float x = float(e) / 255.0f;
    table[4 * e + 0] = x, table[4 * e + 1] = 1.0f - x, table[4 * e + 2] = 0.5f, table[4 * e + 3] = x > 0.6f ? 0.2f * x : 0.0f;
  }
  const std::vector<float> channels = channelMajor(table.data(), 256);
  const SimdComposite headlight = shadedTerms(channels, 100.0f);
  SimdComposite point_light = headlight;  // its vectors from each ray's world origin and direction
  point_light.headlight = false;
  point_light.light_position[0] = 40.0f, point_light.light_position[1] = -10.0f, point_light.light_position[2] = 25.0f;
  forEachSimdTarget([&](const char* target) {
    SCOPED_TRACE(target);
    for (const SimdVolume& sv : {makeSimdVolume(v), makeSimdVolume(v, &pairs)})
      for (const SimdComposite* terms : {&headlight, static_cast<const SimdComposite*>(&point_light)}) rangesCompositeAsOneCallEach(sv, *terms, dims);
  });
}

TEST(Simd, YPairCopyGivesTheSameNumbersAsTheVolume) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    yPairsMatchTheVolume({13, 9, 7});
    yPairsMatchTheVolume({24, 20, 18});  // room for the 12-row gradient inside
    yPairsMatchTheVolume({5, 1, 3});     // one voxel along y: a voxel's pair is itself
    yPairsMatchTheVolume({2, 4, 1});
  });
  // No copy where the sampler reads the volume itself: other types, one voxel along x.
  std::mt19937 rng(2);
  EXPECT_TRUE(yPairs(randomVolume<std::uint16_t>({8, 8, 8}, rng)).empty());
  EXPECT_TRUE(yPairs(randomVolume<std::uint8_t>({1, 8, 8}, rng)).empty());
}

// The renderer with its y-pair copy (kept for many frames) makes the picture the one-shot
// renderer makes from the volume itself, in every mode that samples through the kernels.
// The copy is held beside the voxels, so the two together must fit the memory budget (as the GL
// renderer's converted copy must). Without it the renderer reads the volume: the same numbers,
// as Simd.YPairCopyGivesTheSameNumbersAsTheVolume checks.
TEST(Simd, TheYPairCopyKeepsToTheMemoryBudget) {
  std::mt19937 rng(3);
  const Volume v = randomVolume<std::uint8_t>({40, 36, 30}, rng);
  const std::uint64_t both = 3 * std::uint64_t(v.data.size()) + 4;
  setMemoryBudget(both - 1);
  EXPECT_TRUE(yPairs(v).empty()) << "one byte over the budget";
  setMemoryBudget(both);
  EXPECT_FALSE(yPairs(v).empty()) << "within the budget";
  setMemoryBudget(0);
}

TEST(Simd, ARendererPreparedForManyFramesGivesTheSamePicture) {
  Volume fast, unused;
  ASSERT_NO_FATAL_FAILURE((kernelAndScalarPair<std::uint8_t, std::int32_t>({26, 22, 20}, 255.0, fast, unused)));
  Scene s = smallView({60.0, -40.0, 35.0}, {12.0, 10.0, 9.0}, 0.4);
  s.tf.range = glm::dvec2(fast.range[0], fast.range[1]);
  s.tf.opacity_points = {{fast.range[0], 0.0}, {0.5 * (fast.range[0] + fast.range[1]), 0.0}, {fast.range[1], 0.5}};
  s.shading.enabled = true;
  for (RenderMode mode : {RenderMode::composite, RenderMode::mip, RenderMode::isosurface}) {
    s.render.mode = mode;
    s.render.iso_value = 0.6 * fast.range[1];
    const RenderParams params = makeRenderParams(s, fast);
    const TransferTable table = bakeTransferFunction(s.tf, fast.range);
    const Image plain = renderCpu(fast, params, table);
    EXPECT_TRUE(plain.pixels == renderPrepared(fast, params, table).pixels) << "mode " << int(mode);
    EXPECT_GT(litPixels(plain), 200) << "mode " << int(mode) << " must show the volume";
  }
}

namespace {

// Every bit of the cell mask against its cell's eight corners (the upper ones clamped to the
// volume), for intervals that take few cells, most, none and all.
template <typename T>
void cellMaskMatchesTheCorners(std::array<std::int64_t, 3> dims, std::mt19937& rng) {
  const Volume v = randomVolume<T>(dims, rng);
  const double lo = v.range[0], width = v.range[1] - v.range[0], inf = std::numeric_limits<double>::infinity();
  const double whole = std::floor(lo + 0.5 * width);
  const std::vector<std::pair<double, double>> intervals = {
      {lo + 0.97 * width, inf}, {-inf, lo + 0.03 * width}, {lo + 0.3 * width, lo + 0.6 * width},
      {whole + 0.25, whole + 0.75}, {whole, whole}, {v.range[1] + 1.0, inf}, {-inf, inf}, {2.0, 1.0}};
  const std::int64_t nx = dims[0], ny = dims[1], nz = dims[2];
  for (auto [a, b] : intervals) {
    SCOPED_TRACE(testing::Message() << scalarTypeName(v.type) << " " << nx << "x" << ny << "x" << nz << " [" << a << ", " << b << "]");
    const CellMask mask = cellMask(v, a, b);
    ASSERT_EQ(mask.byte_count, std::size_t((v.voxelCount() + 7) / 8 + 4));
    const CellMask on_one_thread = cellMask(v, a, b, 1);  // --threads 1: the same bits
    ASSERT_EQ(on_one_thread.byte_count, mask.byte_count);
    EXPECT_EQ(std::memcmp(on_one_thread.data(), mask.data(), mask.byte_count), 0);
    std::int64_t wrong = 0, set = 0;
    for (std::int64_t z = 0; z < nz; ++z)
      for (std::int64_t y = 0; y < ny; ++y)
        for (std::int64_t x = 0; x < nx; ++x) {
          double cell_lo = inf, cell_hi = -inf;
          for (std::int64_t k : {z, std::min(z + 1, nz - 1)})
            for (std::int64_t j : {y, std::min(y + 1, ny - 1)})
              for (std::int64_t i : {x, std::min(x + 1, nx - 1)}) {
                cell_lo = std::min(cell_lo, v.voxelValue(i, j, k));
                cell_hi = std::max(cell_hi, v.voxelValue(i, j, k));
              }
          const bool expected = a <= b && cell_lo <= b && cell_hi >= a;  // [a, b] empty when a > b
          const bool bit = mask.cell(std::size_t((z * ny + y) * nx + x));
          wrong += bit != expected;
          set += bit;
        }
    EXPECT_EQ(wrong, 0);
    if (a == -inf && b == inf) {
      EXPECT_EQ(set, v.voxelCount());
    }
    if (!(a <= b) || a > v.range[1]) {
      EXPECT_EQ(set, 0);
    }
  }
}

// A smooth field (sparse above the middle of its range), its cell mask for the values at or
// above `level`, and random rays: the kernels give the same numbers with the mask as
// without, from the volume and (8-bit) from its y-pair copy.
template <typename T>
void cellMaskChangesNoKernelResult(std::array<std::int64_t, 3> dims, double amplitude) {
  Volume v, unused;
  ASSERT_NO_FATAL_FAILURE((kernelAndScalarPair<T, std::int32_t>(dims, amplitude, v, unused)));
  const YPairCopy pairs = yPairs(v);
  const float level = float(v.range[0] + 0.7 * (v.range[1] - v.range[0]));
  const CellMask mask = cellMask(v, level, std::numeric_limits<double>::infinity());
  std::size_t set = 0;
  for (std::int64_t i = 0; i < v.voxelCount(); ++i) set += mask.cell(std::size_t(i));
  ASSERT_GT(set, 0u);
  ASSERT_LT(set, std::size_t(v.voxelCount()) / 2) << "the mask must leave cells out";
  // A TF transparent below `level` (table cells from 178 of 256 on can show), shaded.
  std::vector<float> table(4 * 256, 0.0f);
  const float tf_lo = float(v.range[0]), tf_scale = 255.0f / float(v.range[1] - v.range[0]);
  const int first_cell = int(std::floor((level - tf_lo) * tf_scale));
  for (int e = first_cell + 1; e < 256; ++e) {
    const float x = float(e) / 255.0f;
    table[4 * e + 0] = x, table[4 * e + 1] = 1.0f - x, table[4 * e + 2] = 0.5f, table[4 * e + 3] = 0.05f + 0.3f * x;
  }
  const std::vector<float> channels = channelMajor(table.data(), 256);
  SimdComposite terms = shadedTerms(channels, level);
  terms.tf_lo = tf_lo, terms.tf_scale = tf_scale;
  terms.tf_visible_first_cell = first_cell;
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> pos(-1.0f, float(std::max({dims[0], dims[1], dims[2]})) + 1.0f);
  std::uniform_real_distribution<float> dir(-1.0f, 1.0f);
  int skipped_rays = 0, stopped_rays = 0, hits = 0;
  for (const SimdVolume& sv : {makeSimdVolume(v), makeSimdVolume(v, &pairs)})
    for (int ray = 0; ray < 400; ++ray) {
      float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
      const float t0 = 0.1f, j = 0.61f, step = 0.35f;
      const int first = ray % 7, count = 1 + ray % kSimdRunMax;
      const int at = firstAtOrAbove(sv, o, d, t0, j, step, first, count, level);
      ASSERT_EQ(firstAtOrAbove(sv, o, d, t0, j, step, first, count, level, mask.data()), at) << "ray " << ray;
      hits += at < count;
      float color[3][3] = {{0, 0, 0}, {0, 0, 0}, {0, 0, 0}}, transmittance[3] = {1.0f, 1.0f, 1.0f};
      terms.cell_mask = nullptr;
      const int used0 = compositeRun(sv, terms, o, d, o, d, t0, j, step, first, count, 0.05f, color[0], &transmittance[0]);
      terms.cell_mask = mask.data();
      const int used1 = compositeRun(sv, terms, o, d, o, d, t0, j, step, first, count, 0.05f, color[1], &transmittance[1]);
      ASSERT_EQ(used0, used1) << "ray " << ray;
      ASSERT_EQ(transmittance[0], transmittance[1]) << "ray " << ray;
      for (int c = 0; c < 3; ++c) ASSERT_EQ(color[0][c], color[1][c]) << "ray " << ray << " channel " << c;
      // Compacting: the vectors hold only the samples in the mask, in order. The same samples
      // are used; the products and sums group them into other lanes, a rounding apart.
      terms.compact = true;
      const int used2 = compositeRun(sv, terms, o, d, o, d, t0, j, step, first, count, 0.05f, color[2], &transmittance[2]);
      terms.compact = false;
      ASSERT_EQ(used0, used2) << "ray " << ray;
      ASSERT_NEAR(transmittance[0], transmittance[2], 1e-6f) << "ray " << ray;
      for (int c = 0; c < 3; ++c) ASSERT_NEAR(color[0][c], color[2][c], 1e-5f) << "ray " << ray << " channel " << c;
      skipped_rays += transmittance[0] == 1.0f;
      stopped_rays += used0 < count;
    }
  EXPECT_GT(hits, 40) << "rays must reach the level";
  EXPECT_GT(800 - skipped_rays, 40) << "rays must composite something";
  EXPECT_GT(stopped_rays, 10) << "rays must stop early";

  // Compacting a ray's several ranges in one call: its pieces run on across the ranges' gaps
  // (and over empty ranges) and the ray may stop in any range; it must use the samples and
  // give the numbers that one call per range without the mask gives.
  std::uniform_int_distribution<int> length(0, 300), gap(1, 9), range_count(1, 6);
  int stopped_in_a_later_range = 0, ran_through = 0;
  for (const SimdVolume& sv : {makeSimdVolume(v), makeSimdVolume(v, &pairs)})
    for (int ray = 0; ray < 300; ++ray) {
      float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
      // (a third of the rays cannot stop: with a stop at 0, where T underflows to 0 would
      // depend on how the products are grouped)
      const float t0 = 0.1f, j = 0.37f, step = 0.3f, stop = ray % 3 ? 0.05f : -1.0f;
      std::vector<SampleRange> ranges(std::size_t(range_count(rng)));
      int begin = ray % 5;
      for (SampleRange& r : ranges) r.begin = begin, r.end = begin + length(rng) / (ray % 2 ? 1 : 10), begin = r.end + gap(rng);
      float one_by_one[3] = {0, 0, 0}, t_one = 1.0f;
      int stopped_in = -1;
      terms.cell_mask = nullptr;
      const int used_one = compositeRangesOneByOne(sv, terms, o, d, t0, j, step, ranges, stop, one_by_one, &t_one, stopped_in);
      float together[3] = {0, 0, 0}, t_together = 1.0f;
      CompositeJob job = rayJob(o, d, t0, j, ranges, together, &t_together);
      terms.cell_mask = mask.data(), terms.compact = true;
      compositeRays(sv, terms, step, stop, &job, 1);
      terms.cell_mask = nullptr, terms.compact = false;
      ASSERT_EQ(job.used, used_one) << "ray " << ray;
      ASSERT_NEAR(t_together, t_one, 1e-6f) << "ray " << ray;
      for (int c = 0; c < 3; ++c) ASSERT_NEAR(together[c], one_by_one[c], 1e-5f) << "ray " << ray << " channel " << c;
      stopped_in_a_later_range += stopped_in > 0;
      ran_through += stopped_in < 0 && t_one < 1.0f && ranges.size() > 1;
    }
  EXPECT_GT(stopped_in_a_later_range, 5) << "rays must stop in a range after their first";
  EXPECT_GT(ran_through, 5) << "rays must composite all their ranges";
}

}  // namespace

TEST(Simd, CellMaskBitsAreTheirCellsCornerRanges) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    std::mt19937 rng(3);
    for (std::array<std::int64_t, 3> dims : std::vector<std::array<std::int64_t, 3>>{
             {37, 11, 9}, {64, 8, 8}, {230, 40, 17}, {5, 1, 3}, {1, 7, 6}, {9, 3, 1}, {1, 1, 1},
             {100, 656, 2}}) {  // the last: a piece of 65536 voxels ends inside a plane's last row
      cellMaskMatchesTheCorners<std::uint8_t>(dims, rng);
      cellMaskMatchesTheCorners<std::uint16_t>(dims, rng);
      cellMaskMatchesTheCorners<std::int16_t>(dims, rng);
    }
  });
  std::mt19937 rng(4);
  EXPECT_FALSE(cellMaskSupports(randomVolume<float>({4, 4, 4}, rng)));
  EXPECT_TRUE(cellMask(randomVolume<float>({4, 4, 4}, rng), 0.0, 1.0).empty());
}

TEST(Simd, TheCellMaskChangesNoKernelResult) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    cellMaskChangesNoKernelResult<std::uint8_t>({23, 19, 17}, 255.0);
    cellMaskChangesNoKernelResult<std::uint8_t>({40, 9, 30}, 255.0);
    cellMaskChangesNoKernelResult<std::uint16_t>({23, 19, 17}, 4000.0);
    cellMaskChangesNoKernelResult<std::int16_t>({40, 9, 30}, -3000.0);
  });
}

namespace {

// A 16-bit box of value 990 with a sphere of 2000 beside it, in 0: the box's value lies in the
// first visible cell of the TFs below.
Volume plateauVolume() {
  Volume v = makeVolume({34, 30, 26}, ScalarType::u16);
  for (int k = 0; k < 26; ++k)
    for (int j = 0; j < 30; ++j)
      for (int i = 0; i < 34; ++i) {
        const bool in_box = i >= 6 && i < 20 && j >= 5 && j < 24 && k >= 4 && k < 21;
        const double r = std::sqrt((i - 24.0) * (i - 24.0) + (j - 16.0) * (j - 16.0) + (k - 14.0) * (k - 14.0));
        v.voxels<std::uint16_t>()[(k * 30 + j) * 34 + i] = r < 6.0 ? 2000 : in_box ? 990 : 0;
      }
  computeRange(v);
  return v;
}

}  // namespace

// Through the renderer: with empty-space skipping (which brings the cell mask for composite and
// isosurface with 8- and 16-bit voxels) the picture is the one taken without, to a rounding. A
// 16-bit volume with a plateau whose value lies in the TF's first visible cell (and is the iso
// value): a mask that left out one cell too many would leave the plateau out.
TEST(Simd, TheCellMaskChangesNoPicture) {
  Volume smooth, unused;
  ASSERT_NO_FATAL_FAILURE((kernelAndScalarPair<std::uint8_t, std::int32_t>({34, 30, 26}, 255.0, smooth, unused)));
  const Volume plateau = plateauVolume();
  struct Case {
    const Volume* volume;
    RenderMode mode;
    glm::dvec2 tf_range;
    std::vector<glm::dvec2> opacity;
    double iso;
  };
  const double lo = smooth.range[0], hi = smooth.range[1], width = hi - lo;
  const std::vector<Case> cases = {
      {&smooth, RenderMode::composite, {lo, hi}, {{lo, 0.0}, {lo + 0.62 * width, 0.0}, {hi, 0.6}}, 0.0},
      {&smooth, RenderMode::composite, {lo, hi},
       {{lo, 0.0}, {lo + 0.3 * width, 0.0}, {lo + 0.31 * width, 0.3}, {lo + 0.5 * width, 0.3}, {lo + 0.51 * width, 0.0}, {hi, 0.0}}, 0.0},
      {&smooth, RenderMode::isosurface, {lo, hi}, {{lo, 1.0}, {hi, 1.0}}, lo + 0.66 * width},
      // Table cells 2550 / 4095 values wide: 990 lies in the first that can show, [989.5, 990.1).
      {&plateau, RenderMode::composite, {0.0, 2550.0}, {{0.0, 0.0}, {989.9, 0.0}, {990.2, 0.3}, {2550.0, 0.3}}, 0.0},
      {&plateau, RenderMode::isosurface, {0.0, 2550.0}, {{0.0, 1.0}, {2550.0, 1.0}}, 990.0}};
  for (const Case& c : cases) {
    const Volume& v = *c.volume;
    Scene s = smallView({70.0, -50.0, 45.0}, {17.0, 15.0, 13.0}, 0.4);
    s.shading.enabled = true;
    s.render.mode = c.mode;
    s.render.iso_value = c.iso;
    s.tf.range = c.tf_range;
    s.tf.opacity_points = c.opacity;
    RenderParams params = makeRenderParams(s, v);
    const TransferTable table = bakeTransferFunction(s.tf, v.range);
    for (bool prepared : {false, true}) {
      SCOPED_TRACE(testing::Message() << scalarTypeName(v.type) << " mode " << int(c.mode) << " prepared " << prepared);
      // Skipping by bricks and cells; by bricks alone (the ablation's switch); not at all.
      CpuRenderer with(v), bricks_only(v), without(v);
      if (prepared) with.prepareForManyFrames(), bricks_only.prepareForManyFrames(), without.prepareForManyFrames();
      bricks_only.useCellMask(false);
      params.mode.w = 1;
      const Image a = renderCpu(with, params, table), by_bricks = renderCpu(bricks_only, params, table);
      params.mode.w = 0;
      const Image b = renderCpu(without, params, table);
      // Runs split at other samples composite in other groups of lanes: a rounding apart.
      for (const Image* other : {&b, &by_bricks}) {
        float largest = 0.0f;
        for (std::size_t i = 0; i < a.pixels.size(); ++i)
          for (int ch = 0; ch < 4; ++ch) largest = std::max(largest, std::abs(a.pixels[i][ch] - other->pixels[i][ch]));
        EXPECT_LT(largest, 1e-5f) << (other == &b ? "without skipping" : "by bricks alone");
      }
      EXPECT_GT(litPixels(a), 150) << "the volume must show";
    }
  }
}

// One renderer kept while the TF moves (the viewer's case): the cell mask is built again when
// the interval of visible values changes, so each picture is that of a fresh renderer. Going
// from a TF that hides the plateau to one that shows it would lose the plateau with a stale
// mask.
TEST(Simd, AKeptRendererFollowsTheTransferFunctionsVisibleValues) {
  const Volume v = plateauVolume();
  Scene s = smallView({70.0, -50.0, 45.0}, {17.0, 15.0, 13.0}, 0.4);
  s.tf.range = glm::dvec2(0.0, 2550.0);
  CpuRenderer kept(v);
  kept.prepareForManyFrames();
  const std::vector<std::vector<glm::dvec2>> tfs = {
      {{0.0, 0.0}, {1500.0, 0.0}, {1600.0, 0.3}, {2550.0, 0.3}},   // the sphere only
      {{0.0, 0.0}, {900.0, 0.0}, {1000.0, 0.3}, {2550.0, 0.3}},    // plateau and sphere
      {{0.0, 0.0}, {1500.0, 0.0}, {1600.0, 0.3}, {2550.0, 0.3}}};  // the sphere only again
  int shown[3] = {0, 0, 0};
  for (int t = 0; t < 3; ++t) {
    s.tf.opacity_points = tfs[std::size_t(t)];
    const RenderParams params = makeRenderParams(s, v);
    const TransferTable table = bakeTransferFunction(s.tf, v.range);
    const Image a = renderCpu(kept, params, table);
    EXPECT_TRUE(a.pixels == renderPrepared(v, params, table).pixels) << "TF " << t;
    shown[t] = litPixels(a);
  }
  EXPECT_GT(shown[1], shown[0] + 100) << "the plateau must show under the second TF and not the first";
  EXPECT_EQ(shown[0], shown[2]);
}
