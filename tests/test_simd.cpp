// The vectorised sampler must give the scalar sampler's values at the same positions.
#include <gtest/gtest.h>

#include <random>

#include "cpu/sampler.h"
#include "cpu/simd_sampler.h"
#include "test_support.h"

using namespace voxray;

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
    for (int i = 0; i < count; ++i) {
      float t = t0 + (float(first + i) + j) * step;
      glm::vec3 p = glm::vec3(o[0], o[1], o[2]) + t * glm::vec3(d[0], d[1], d[2]);
      float expected = scalar.trilinear(p);
      ASSERT_NEAR(out[i], expected, 1e-3f * std::max(1.0f, std::abs(expected)))
          << scalarTypeName(v.type) << " ray " << ray << " sample " << i;
    }
  }
}

}  // namespace

TEST(Simd, MatchesTheScalarSamplerOnEverySupportedType) {
  compareAlongRandomRays<std::uint8_t>({13, 9, 7});
  compareAlongRandomRays<std::uint16_t>({13, 9, 7});
  compareAlongRandomRays<std::int16_t>({13, 9, 7});
  compareAlongRandomRays<float>({13, 9, 7});
}

TEST(Simd, HandlesOneVoxelAxesAndTinyVolumes) {
  compareAlongRandomRays<std::uint8_t>({5, 1, 3});
  compareAlongRandomRays<std::uint8_t>({4, 1, 1});  // 4 bytes: the smallest it takes
  compareAlongRandomRays<std::int16_t>({1, 2, 2});
}

TEST(Simd, ReportsItsTarget) {
  std::string name = simdTargetName();
  EXPECT_FALSE(name.empty());
  std::printf("  SIMD target: %s\n", name.c_str());
  Volume tiny = makeVolume({1, 1, 3}, ScalarType::u8);
  EXPECT_FALSE(simdSupports(tiny)) << "fewer than 4 bytes: the scalar path";
  EXPECT_FALSE(simdSupports(makeVolume({4, 4, 4}, ScalarType::f64)));
}
