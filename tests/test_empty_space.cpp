// Empty-space skipping must leave the picture unchanged and take fewer samples.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <limits>
#include <random>

#include "core/empty_space.h"
#include "core/image.h"
#include "cpu/cpu_renderer.h"
#include "cpu/simd_sampler.h"
#include "test_support.h"

using namespace voxray;
using namespace voxray::test;

namespace {

// Two blobs in a large empty box, with a thin shell: much empty space, sharp edges.
Volume sparseVolume() {
  return proceduralVolume({70, 50, 41}, [](int i, int j, int k) {
    double a = std::sqrt((i - 20.0) * (i - 20.0) + (j - 25.0) * (j - 25.0) + (k - 20.0) * (k - 20.0));
    double b = std::sqrt((i - 52.0) * (i - 52.0) + (j - 20.0) * (j - 20.0) + (k - 25.0) * (k - 25.0));
    double v = std::max(0.0, 100.0 - 9.0 * a) + (std::abs(b - 9.0) < 1.0 ? 80.0 : 0.0);
    return float(v);
  });
}

Image renderWithSkipping(const Volume& v, const Scene& s, bool skip, RenderStats* stats) {
  RenderParams params = makeRenderParams(s, v);
  params.mode.w = skip ? 1 : 0;
  return renderCpu(v, params, bakeTransferFunction(s.tf, v.range), 0, stats);
}

}  // namespace

TEST(EmptySpace, BrickRangesCoverEveryVoxelASampleInTheBrickCanRead) {
  std::mt19937 rng(5);
  // Integer voxels are compared as integers, floats as floats with NaN and Inf left out: each
  // type against the voxels themselves.
  for (ScalarType type : {ScalarType::f32, ScalarType::u8, ScalarType::i16}) {
    Volume v = makeVolume({19, 17, 10}, type);
    std::uniform_int_distribution<int> u(type == ScalarType::u8 ? 0 : -3000, type == ScalarType::u8 ? 255 : 3000);
    visitScalarType(type, [&](auto tag) {
      using T = decltype(tag);
      T* voxels = v.voxels<T>();
      for (std::int64_t i = 0; i < v.voxelCount(); ++i) voxels[i] = T(u(rng));
      if constexpr (std::is_floating_point_v<T>) {
        voxels[5] = std::numeric_limits<T>::quiet_NaN();
        voxels[200] = std::numeric_limits<T>::infinity();
        voxels[3000] = -std::numeric_limits<T>::infinity();
      }
    });
    // 8^3 (composite, isosurface, the shader) and 4^3 (the CPU's MIP and MinIP), and 2^3.
    for (int shift : {kBrickShift, kExtremeBrickShift, 1}) {
      const int size = 1 << shift;
      BrickGrid grid = buildBrickGrid(v, shift);
      EXPECT_EQ(grid.shift, shift);
      EXPECT_EQ(grid.bricks, glm::ivec3((19 + size - 1) / size, (17 + size - 1) / size, (10 + size - 1) / size));
      for (int bz = 0; bz < grid.bricks.z; ++bz)
        for (int by = 0; by < grid.bricks.y; ++by)
          for (int bx = 0; bx < grid.bricks.x; ++bx) {
            float lo = 1e9f, hi = -1e9f;
            for (int k = std::max(0, bz * size - 1); k <= std::min(9, bz * size + size); ++k)
              for (int j = std::max(0, by * size - 1); j <= std::min(16, by * size + size); ++j)
                for (int i = std::max(0, bx * size - 1); i <= std::min(18, bx * size + size); ++i) {
                  const float x = float(v.voxelValue(i, j, k));
                  if (!std::isfinite(x)) continue;
                  lo = std::min(lo, x), hi = std::max(hi, x);
                }
            glm::vec2 r = grid.range[grid.index({bx, by, bz})];
            EXPECT_EQ(r.x, lo) << scalarTypeName(type) << ", shift " << shift << ": " << bx << by << bz;
            EXPECT_EQ(r.y, hi) << scalarTypeName(type) << ", shift " << shift << ": " << bx << by << bz;
          }
    }
  }
}

TEST(EmptySpace, SkippingDoesNotChangeThePicture) {
  Volume v = sparseVolume();
  struct Case {
    RenderMode mode;
    bool shading;
    bool clip;
  };
  for (Case c : {Case{RenderMode::composite, false, false}, Case{RenderMode::composite, true, true},
                 Case{RenderMode::accumulate, false, false}, Case{RenderMode::isosurface, true, false},
                 Case{RenderMode::isosurface, false, true}, Case{RenderMode::mip, false, false},
                 Case{RenderMode::minip, false, true}}) {
    Scene s;
    s.render.mode = c.mode;
    s.render.iso_value = 50.0;
    s.shading.enabled = c.shading;
    s.tf.opacity_points = {{0.0, 0.0}, {30.0, 0.0}, {100.0, 0.4}};
    if (c.clip) s.clip.planes = {{0.2, 1.0, 0.1, -0.55}};
    Volume volume = v;
    if (c.mode == RenderMode::minip) {  // the minimum is mostly 0 here: show 0 as white
      // and put the volume's minimum in one corner, so that rays do not stop at their
      // first 0 (MinIP ends there: no sample is lower) and the leaps are what is tested.
      volume.voxels<float>()[0] = -1.0f;
      computeRange(volume);
      s.tf.color_points = {{0.0, 1, 1, 1}, {100.0, 0, 0, 0}};
      s.tf.opacity_points = {{0.0, 1.0}, {100.0, 1.0}};
    }
    s.image.width = 72;
    s.image.height = 54;
    RenderStats all, skipped;
    auto a = toRgba8(renderWithSkipping(volume, s, false, &all));
    auto b = toRgba8(renderWithSkipping(volume, s, true, &skipped));
    EXPECT_GT(psnr(a, b), 60.0) << renderModeName(c.mode);
    std::printf("  skipping %-10s %s: %.1f dB, samples %llu -> %llu\n", renderModeName(c.mode), c.clip ? "clip" : "    ",
                psnr(a, b), (unsigned long long)all.samples, (unsigned long long)skipped.samples);
    EXPECT_LT(skipped.samples, all.samples * 3 / 4) << renderModeName(c.mode) << ": skipping saved too little";
    int lit = 0;
    for (std::size_t i = 0; i < a.size(); i += 4) lit += a[i] + a[i + 1] + a[i + 2] > 20;
    EXPECT_GT(lit, 80) << "the test scene must show something";
  }
}

TEST(EmptySpace, OccupancyFollowsTheTransferFunction) {
  Volume v = sparseVolume();
  BrickGrid grid = buildBrickGrid(v);
  Scene s;
  s.tf.opacity_points = {{0.0, 0.0}, {30.0, 0.0}, {100.0, 0.4}};
  RenderParams p = makeRenderParams(s, v);
  auto some = occupancy(grid, bakeTransferFunction(s.tf, v.range), p);
  s.tf.opacity_points = {{0.0, 0.0}, {90.0, 0.0}, {100.0, 0.4}};
  auto fewer = occupancy(grid, bakeTransferFunction(s.tf, v.range), p);
  s.tf.opacity_points = {{0.0, 0.1}, {100.0, 0.1}};
  auto all = occupancy(grid, bakeTransferFunction(s.tf, v.range), p);
  auto count = [](const std::vector<std::uint8_t>& o) { return std::count(o.begin(), o.end(), 1); };
  EXPECT_GT(count(some), 0);
  EXPECT_LT(count(some), std::ptrdiff_t(some.size()) / 2);
  EXPECT_LT(count(fewer), count(some));
  EXPECT_EQ(count(all), std::ptrdiff_t(all.size()));
  s.render.mode = RenderMode::mip;  // needs every sample
  auto mip = occupancy(grid, bakeTransferFunction(s.tf, v.range), makeRenderParams(s, v));
  EXPECT_EQ(count(mip), std::ptrdiff_t(mip.size()));
}

// MIP and MinIP take a ray's bricks brightest first (darkest first for MinIP). The result
// must be exactly that of taking every sample, and on a ramp that rises along the rays,
// where front to back every brick can still raise the maximum (a falling one for MinIP), only about one brick's
// samples may be taken. The long volume (525 bricks along x) has rays of hundreds of bricks.
TEST(EmptySpace, MipTakesTheBrightestBrickFirstWithTheSameResult) {
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> noise(0.0f, 4.0f);
  for (int length : {96, 4200}) {
    for (RenderMode mode : {RenderMode::mip, RenderMode::minip}) {
      // Rising along the rays for MIP, falling for MinIP: front to back is the worst order.
      Volume v = proceduralVolume({length, 12, 10}, [&](int i, int, int) {
        return float(mode == RenderMode::mip ? i : length - i) + noise(rng);
      });
      Scene s = alongTheRows(v, mode);
      s.render.step = 0.5;
      s.render.jitter = true;
      s.tf.color_points = {{0.0, 0, 0, 0}, {double(length) + 4.0, 1, 1, 1}};
      RenderStats all, skipped;
      Image a = renderWithSkipping(v, s, false, &all);
      Image b = renderWithSkipping(v, s, true, &skipped);
      ASSERT_EQ(a.pixels.size(), b.pixels.size());
      int differ = 0;
      for (std::size_t i = 0; i < a.pixels.size(); ++i) differ += a.pixels[i] != b.pixels[i];
      EXPECT_EQ(differ, 0) << renderModeName(mode) << " length " << length;
      std::printf("  %-5s length %4d: samples %llu -> %llu\n", renderModeName(mode), length,
                  (unsigned long long)all.samples, (unsigned long long)skipped.samples);
      if (length == 96) {
        // One brick along the ray holds 16 samples at step 0.5; its apron reaches the next.
        EXPECT_LT(skipped.samples, all.samples / 4) << renderModeName(mode);
      }
    }
  }
}

// Forty blobs of random brightness (20 to 100) and size at random places in a volume of `dims`,
// over a floor of 10; with `inverted`, 110 minus that (for MinIP). Noise of up to 3 on top.
Volume blobVolume(std::array<std::int64_t, 3> dims, unsigned seed, bool inverted) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> along_x(4.0, double(dims[0]) - 4.0), along_y(4.0, double(dims[1]) - 4.0),
      along_z(4.0, double(dims[2]) - 4.0);
  std::uniform_real_distribution<double> radius(2.0, 7.0), level(20.0, 100.0);
  struct Blob {
    double x, y, z, r, v;
  };
  std::vector<Blob> blobs(40);
  for (Blob& b : blobs) b = {along_x(rng), along_y(rng), along_z(rng), radius(rng), level(rng)};
  std::uniform_real_distribution<float> noise(0.0f, 3.0f);
  return proceduralVolume(dims, [&](int i, int j, int k) {
    double value = 10.0;
    for (const Blob& b : blobs) {
      const double d = std::sqrt((i - b.x) * (i - b.x) + (j - b.y) * (j - b.y) + (k - b.z) * (k - b.z));
      if (d < b.r) value = std::max(value, b.v * (1.0 - 0.5 * d / b.r));
    }
    return float(inverted ? 110.0 - value : value) + noise(rng);
  });
}

// The centre of a volume of `dims` seen from `eye` in perspective, with jitter, step 0.5.
Scene blobScene(std::array<std::int64_t, 3> dims, glm::dvec3 eye, double fov_deg, int width, int height) {
  Scene s;
  s.render.step = 0.5;
  s.render.jitter = true;
  s.camera.position = eye;
  s.camera.target = glm::dvec3(double(dims[0]), double(dims[1]), double(dims[2])) * 0.5 - 0.5;
  s.camera.up = {0.0, 0.0, 1.0};
  s.camera.fov_deg = fov_deg;
  s.image.width = width;
  s.image.height = height;
  return s;
}

// Blobs at random depths, seen in perspective with jitter, so that neighbouring rays find their
// extremes in other bricks and at other depths: every MIP and MinIP pixel with skipping must be
// that of taking every sample.
void expectSkippedExtremesAreExact(std::array<std::int64_t, 3> dims, glm::dvec3 eye, double fov_deg, int width, int height,
                                   unsigned seed) {
  for (RenderMode mode : {RenderMode::mip, RenderMode::minip}) {
    Volume v = blobVolume(dims, seed, mode == RenderMode::minip);
    Scene s = blobScene(dims, eye, fov_deg, width, height);
    s.render.mode = mode;
    s.tf.range = glm::dvec2(0.0, 115.0);
    s.tf.color_points = {{0.0, 0, 0, 0}, {115.0, 1, 1, 1}};
    s.tf.opacity_points = {{0.0, 1.0}, {115.0, 1.0}};
    RenderStats all, skipped;
    Image a = renderWithSkipping(v, s, false, &all);
    Image b = renderWithSkipping(v, s, true, &skipped);
    int differ = 0, bright = 0;
    for (std::size_t i = 0; i < a.pixels.size(); ++i) {
      differ += a.pixels[i] != b.pixels[i];
      bright += mode == RenderMode::mip ? a.pixels[i].r > 0.5f : a.pixels[i].r < 0.6f;
    }
    EXPECT_EQ(differ, 0) << renderModeName(mode);
    EXPECT_GT(bright, int(a.pixels.size()) / 17) << renderModeName(mode) << ": the blobs must be in view";
    EXPECT_LT(skipped.samples, all.samples * 9 / 10) << renderModeName(mode);
    std::printf("  %-5s blobs: samples %llu -> %llu\n", renderModeName(mode), (unsigned long long)all.samples,
                (unsigned long long)skipped.samples);
  }
}

// After the first ray of a tile, MIP and MinIP take first the samples where a neighbouring ray
// found its extreme, then front to back what can still pass it.
TEST(EmptySpace, MipAndMinipFromTheNeighboursExtremeGiveTheSameResult) {
  expectSkippedExtremesAreExact({64, 52, 45}, {120.0, -70.0, 60.0}, 30.0, 80, 64, 17);
}

// The rows of a tile after its first walk their bricks side by side (walkBricks), 64 bricks a
// call: rays along a long volume cross more than 100 bricks each, and the outer rays graze its
// faces, where the grid ends on one axis before the others. 45 columns, so that the last strip
// of a tile has fewer rays than lanes. On every SIMD target (16, 8, 4 or 1 rays a vector).
TEST(EmptySpace, MipAndMinipWalkingRowsSideBySideGiveTheSameResult) {
  forEachSimdTarget([](const char* target) {
    SCOPED_TRACE(target);
    expectSkippedExtremesAreExact({900, 20, 18}, {-60.0, 14.0, 12.0}, 2.5, 45, 40, 23);
  });
}

// Composite and isosurface rows walk their bricks side by side too (each brick's occupancy its
// key), each ray then taking its occupied stretches until it is opaque or hits the surface:
// along the long volume, more than 64 bricks a ray, shaded, on every SIMD target, the pictures
// must be those without skipping.
TEST(EmptySpace, CompositeAndIsosurfaceRowsWalkingSideBySideChangeNoPicture) {
  const std::array<std::int64_t, 3> dims = {900, 20, 18};
  const Volume v = blobVolume(dims, 29, false);
  // In perspective, 45 columns (a last strip narrower than the lanes); and orthographic along -x,
  // so that the rays' y and z components are 0 and their x steps negative.
  Scene perspective = blobScene(dims, {-60.0, 14.0, 12.0}, 2.5, 45, 40);
  Scene along_axis = blobScene(dims, {1000.0, 9.5, 8.5}, 30.0, 40, 40);
  along_axis.camera.projection = Projection::orthographic;
  along_axis.camera.ortho_height = 24.0;
  forEachSimdTarget([&](const char* target) {
    for (const Scene* view : {&perspective, &along_axis})
      for (RenderMode mode : {RenderMode::composite, RenderMode::isosurface}) {
        SCOPED_TRACE(std::string(target) + " " + renderModeName(mode) + (view == &along_axis ? " along -x" : ""));
        Scene s = *view;
        s.render.mode = mode;
        s.render.iso_value = 80.0;
        s.shading.enabled = true;
        s.tf.opacity_points = {{0.0, 0.0}, {30.0, 0.0}, {100.0, 0.15}};
        RenderStats all, skipped;
        auto a = toRgba8(renderWithSkipping(v, s, false, &all));
        auto b = toRgba8(renderWithSkipping(v, s, true, &skipped));
        EXPECT_GT(psnr(a, b), 60.0);
        EXPECT_LT(skipped.samples, all.samples / 2) << "skipping saved too little";
        int lit = 0;
        for (std::size_t i = 0; i < a.size(); i += 4) lit += a[i] + a[i + 1] + a[i + 2] > 20;
        EXPECT_GT(lit, 100) << "the blobs must be in view";
        std::printf("  %-10s %-8s %s: %.1f dB, samples %llu -> %llu, %d lit\n", renderModeName(mode), target,
                    view == &along_axis ? "ortho" : "persp", psnr(a, b), (unsigned long long)all.samples,
                    (unsigned long long)skipped.samples, lit);
      }
  });
}
