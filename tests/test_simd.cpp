// The vectorised sampler must give the scalar sampler's values at the same positions.
#include <gtest/gtest.h>

#include <tuple>

#include <algorithm>
#include <limits>
#include <random>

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
    // Stopping at a maximum (MIP at the volume's maximum): up to and including the first
    // sample at or above it.
    const float stop = out[count / 2];
    int expected_folded = 1 + int(std::find_if(out, out + count, [&](float x) { return x >= stop; }) - out);
    float stop_lo = inf, stop_hi = -inf;
    double stop_sum = 0.0;
    ASSERT_EQ(reduceRun(sv, o, d, t0, j, step, first, count, -inf, stop, &stop_lo, &stop_hi, &stop_sum),
              expected_folded);
    ASSERT_EQ(stop_hi, *std::max_element(out, out + expected_folded));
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

// The y-pair copy of an 8-bit volume must give every kernel exactly the numbers the volume
// gives: the same voxels, lerped in the same order.
void yPairsMatchTheVolume(std::array<std::int64_t, 3> dims) {
  std::mt19937 rng(5);
  Volume v = randomVolume<std::uint8_t>(dims, rng);
  const YPairCopy pairs = yPairs(v);
  ASSERT_EQ(pairs.size(), 2 * v.data.size() + 4);
  const SimdVolume plain = makeSimdVolume(v), paired = makeSimdVolume(v, &pairs);
  ASSERT_EQ(plain.y_pairs, nullptr);
  ASSERT_EQ(paired.y_pairs, pairs.data());
  // A TF that shows every value, shaded from a third of the range up, with a headlight.
  std::vector<float> table(4 * 256);
  for (int e = 0; e < 256; ++e) {
    const float x = float(e) / 255.0f;
    table[4 * e + 0] = x, table[4 * e + 1] = 1.0f - x, table[4 * e + 2] = 0.5f, table[4 * e + 3] = 0.02f + 0.1f * x;
  }
  SimdComposite terms;
  terms.tf_rgba = table.data();
  terms.tf_size = 256;
  terms.tf_visible_first_cell = 0, terms.tf_visible_last_cell = 254;
  terms.shading = true;
  terms.threshold = 80.0f;
  terms.gradient_h = 1.0f;
  for (int c = 0; c < 3; ++c) terms.gradient_to_world[4 * c] = 1.0f;
  terms.light_color[0] = terms.light_color[1] = terms.light_color[2] = 1.0f;
  terms.ambient = 0.2f, terms.diffuse = 0.7f, terms.specular = 0.3f, terms.shininess = 20.0f;
  std::uniform_real_distribution<float> pos(-1.0f, float(std::max({dims[0], dims[1], dims[2]})) + 1.0f);
  std::uniform_real_distribution<float> dir(-1.0f, 1.0f);
  const float inf = std::numeric_limits<float>::infinity();
  for (int ray = 0; ray < 300; ++ray) {
    float o[3] = {pos(rng), pos(rng), pos(rng)}, d[3] = {dir(rng), dir(rng), dir(rng)};
    const float t0 = 0.1f, j = 0.61f, step = 0.35f;
    const int first = ray % 7, count = 1 + ray % kSimdRunMax;
    float a[kSimdRunMax], b[kSimdRunMax];
    sampleRun(plain, o, d, t0, j, step, first, count, a);
    sampleRun(paired, o, d, t0, j, step, first, count, b);
    for (int i = 0; i < count; ++i) ASSERT_EQ(a[i], b[i]) << "ray " << ray << " sample " << i;
    float lo[2] = {inf, inf}, hi[2] = {-inf, -inf};
    double sum[2] = {0.0, 0.0};
    reduceRun(plain, o, d, t0, j, step, first, count, -inf, inf, &lo[0], &hi[0], &sum[0]);
    reduceRun(paired, o, d, t0, j, step, first, count, -inf, inf, &lo[1], &hi[1], &sum[1]);
    ASSERT_EQ(lo[0], lo[1]);
    ASSERT_EQ(hi[0], hi[1]);
    ASSERT_EQ(sum[0], sum[1]);
    for (int c = 0; c < 3; ++c) terms.world_direction[c] = d[c];
    float color[2][3] = {{0, 0, 0}, {0, 0, 0}}, transmittance[2] = {1.0f, 1.0f};
    const int used0 = compositeRun(plain, terms, o, d, t0, j, step, first, count, 0.05f, color[0], &transmittance[0]);
    const int used1 = compositeRun(paired, terms, o, d, t0, j, step, first, count, 0.05f, color[1], &transmittance[1]);
    ASSERT_EQ(used0, used1) << "ray " << ray;
    ASSERT_EQ(transmittance[0], transmittance[1]) << "ray " << ray;
    for (int c = 0; c < 3; ++c) ASSERT_EQ(color[0][c], color[1][c]) << "ray " << ray << " channel " << c;
  }
}

}  // namespace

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
    CpuRenderer prepared(fast);
    prepared.prepareForManyFrames();
    const Image paired = renderCpu(prepared, params, table);
    EXPECT_TRUE(plain.pixels == paired.pixels) << "mode " << int(mode);
    int shown = 0;
    for (const glm::vec4& p : plain.pixels) shown += p.a > 0.1f;
    EXPECT_GT(shown, 200) << "mode " << int(mode) << " must show the volume";
  }
}
