// Closed-form checks of the CPU ray marcher against DESIGN.md §5.
#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "core/blue_noise.h"
#include "core/image.h"
#include "cpu/sampler.h"
#include "test_support.h"

using namespace voxray;
using namespace voxray::test;

namespace {

Scene constantOpacityScene(double alpha) {
  Scene s;
  s.tf.color_points = {{0.0, 1, 1, 1}, {2.0, 1, 1, 1}};
  s.tf.opacity_points = {{0.0, alpha}, {2.0, alpha}};
  s.tf.unit_distance = 1.0;
  s.render.jitter = false;
  s.render.early_exit = 1.0;
  s.image.background = {0, 0, 0, 0};
  return s;
}

}  // namespace

TEST(Render, BeerLambertThroughConstantBlock) {
  // 16 voxels of spacing 1.5 along x: the ray crosses L = 24 world units.
  Volume v = proceduralVolume({16, 8, 8}, [](int, int, int) { return 1.0f; }, {1.5, 1.5, 1.5});
  for (double alpha : {0.02, 0.05}) {
    for (double step : {1.0, 0.5, 0.25}) {
      Scene s = constantOpacityScene(alpha);
      s.render.step = step;
      s.image.width = s.image.height = 9;
      lookAlongAxis(s, v, 0, 6.0);
      Image img = render(v, s);
      double expected = 1.0 - std::pow(1.0 - alpha, 24.0 / 1.0);  // unit distance 1
      EXPECT_NEAR(img.at(4, 4).a, expected, 2e-4) << "alpha " << alpha << " step " << step;
      EXPECT_NEAR(img.at(4, 4).r, expected, 2e-4);  // white, premultiplied
    }
  }
}

TEST(Render, UnitDistanceScalesOpacity) {
  Volume v = proceduralVolume({10, 4, 4}, [](int, int, int) { return 1.0f; });
  Scene s = constantOpacityScene(0.2);
  s.tf.unit_distance = 2.5;
  s.image.width = s.image.height = 3;
  lookAlongAxis(s, v, 0, 3.0);
  EXPECT_NEAR(render(v, s).at(1, 1).a, 1.0 - std::pow(0.8, 10.0 / 2.5), 2e-4);
}

TEST(Render, EarlyExitStopsTheRay) {
  Volume v = proceduralVolume({64, 4, 4}, [](int, int, int) { return 1.0f; });
  Scene s = constantOpacityScene(0.5);
  s.render.early_exit = 0.9;
  s.image.width = s.image.height = 3;
  lookAlongAxis(s, v, 0, 3.0);
  RenderStats stats;
  Image img = render(v, s, 1, &stats);
  // alpha after k unit samples of α_Δ = 1 - 0.5^0.5: stops at the first k with 1 - 0.5^(k/2) >= 0.9.
  int k = int(std::ceil(2.0 * std::log(0.1) / std::log(0.5) - 1e-9));
  EXPECT_NEAR(img.at(1, 1).a, 1.0 - std::pow(0.5, 0.5 * k), 1e-4);
  EXPECT_EQ(stats.samples, std::uint64_t(9 * k));
}

TEST(Render, SameImageAtStepOneHalfAndQuarter) {
  // A smooth blob, semi-transparent: the picture must not depend on the step.
  Volume v = proceduralVolume({48, 48, 48}, [](int i, int j, int k) {
    double r2 = (i - 23.5) * (i - 23.5) + (j - 23.5) * (j - 23.5) + (k - 23.5) * (k - 23.5);
    return float(std::exp(-r2 / (2 * 10.0 * 10.0)));
  });
  auto image_at = [&](double step) {
    Scene s;
    s.render.step = step;
    s.render.jitter = false;
    s.tf.color_points = {{0.0, 0.2, 0.4, 1.0}, {1.0, 1.0, 0.8, 0.3}};
    s.tf.opacity_points = {{0.0, 0.0}, {1.0, 0.15}};
    s.image.width = s.image.height = 64;
    return toRgba8(render(v, s));
  };
  auto a = image_at(1.0), b = image_at(0.5), c = image_at(0.25);
  EXPECT_GT(psnr(a, c), 40.0);
  EXPECT_GT(psnr(b, c), 45.0);
  // The blob is visible: this would pass trivially on an empty picture otherwise.
  int bright = 0;
  for (std::size_t i = 0; i < c.size(); i += 4) bright += c[i] > 40;
  EXPECT_GT(bright, 500);
}

TEST(Sampler, TrilinearIsExactOnALinearRamp) {
  auto ramp = [](double x, double y, double z) { return 2.0 * x - 3.0 * y + 0.5 * z + 7.0; };
  Volume v = proceduralVolume({7, 6, 5}, [&](int i, int j, int k) { return float(ramp(i, j, k)); });
  VoxelSampler<float> sampler(v);
  std::mt19937 rng(7);
  std::uniform_real_distribution<double> ux(0, 6), uy(0, 5), uz(0, 4);
  for (int n = 0; n < 1000; ++n) {
    glm::dvec3 p(ux(rng), uy(rng), uz(rng));
    EXPECT_NEAR(sampler.trilinear(glm::vec3(p)), ramp(p.x, p.y, p.z), 1e-4);
  }
  // Outside the centres the value is clamped to the border (box edge at -0.5 and n - 0.5).
  EXPECT_NEAR(sampler.trilinear({-0.5f, 2.0f, 2.0f}), ramp(0, 2, 2), 1e-5);
  EXPECT_NEAR(sampler.trilinear({6.5f, 2.0f, 2.0f}), ramp(6, 2, 2), 1e-5);
  EXPECT_NEAR(sampler.nearest({2.4f, 3.6f, 0.2f}), ramp(2, 4, 0), 1e-5);
}

TEST(Sampler, NativeTypesReadTheSameValues) {
  Volume v = makeVolume({3, 3, 3}, ScalarType::i16);
  for (int i = 0; i < 27; ++i) v.voxels<std::int16_t>()[i] = std::int16_t(-1000 + 100 * i);
  VoxelSampler<std::int16_t> sampler(v);
  EXPECT_FLOAT_EQ(sampler.trilinear({0.5f, 0.0f, 0.0f}), -950.0f);
  EXPECT_FLOAT_EQ(sampler.trilinear({2.0f, 2.0f, 2.0f}), 1600.0f);
}

// MIP, MinIP and average of a random volume seen along x with step 1: the samples
// fall on voxel centres, so each pixel is the max / min / mean of one voxel row.
TEST(Render, MipMinipAverageMatchTheVoxelRows) {
  const int nx = 9, ny = 6, nz = 5;
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> u(0.0f, 100.0f);
  std::vector<float> values(nx * ny * nz);
  for (float& x : values) x = u(rng);
  Volume v = proceduralVolume({nx, ny, nz}, [&](int i, int j, int k) { return values[(k * ny + j) * nx + i]; });
  for (RenderMode mode : {RenderMode::mip, RenderMode::minip, RenderMode::average}) {
    Scene s = alongTheRows(v, mode);
    Image img = render(v, s);
    for (int py = 0; py < nz; ++py)
      for (int px = 0; px < ny; ++px) {
        // Looking along +x with up +z, screen right is -y and row 0 is the top (+z).
        int j = ny - 1 - px, k = nz - 1 - py;
        float lo = 1e9f, hi = -1e9f, sum = 0;
        for (int i = 0; i < nx; ++i) {
          float x = values[(k * ny + j) * nx + i];
          lo = std::min(lo, x), hi = std::max(hi, x), sum += x;
        }
        float expected = mode == RenderMode::mip ? hi : mode == RenderMode::minip ? lo : sum / nx;
        EXPECT_NEAR(img.at(px, py).r, expected / 100.0f, 2e-3) << renderModeName(mode) << " " << px << "," << py;
      }
  }
}

// No sample exceeds the volume's maximum, so MIP stops at the first sample that reaches
// it (MinIP at the minimum): a wall of the maximum from x = 3 ends every ray after 4
// samples, with the picture unchanged.
TEST(Render, MipAndMinipStopAtTheVolumesExtremes) {
  for (RenderMode mode : {RenderMode::mip, RenderMode::minip}) {
    WallCase c = wallCase(mode);
    RenderStats stats;
    Image img = renderCpu(c.volume, c.params, c.table, 0, &stats);
    EXPECT_EQ(stats.samples, std::uint64_t(img.width * img.height * (kWall + 1))) << renderModeName(mode);
    for (int py = 0; py < img.height; ++py)
      for (int px = 0; px < img.width; ++px) EXPECT_NEAR(img.at(px, py).r, c.extreme / 100.0f, 1e-3) << renderModeName(mode);
  }
}

// A distance field's isosurface is a sphere: its silhouette has the right radius.
TEST(Render, IsosurfaceOfDistanceFieldHasTheRightRadius) {
  const double radius = 20.0;
  Volume v = proceduralVolume({64, 64, 64}, [](int i, int j, int k) {
    return float(std::sqrt((i - 31.5) * (i - 31.5) + (j - 31.5) * (j - 31.5) + (k - 31.5) * (k - 31.5)));
  });
  // Values rise outward, so shade the inside: iso on the negated field.
  Volume inside = proceduralVolume({64, 64, 64}, [&](int i, int j, int k) { return float(40.0) - float(v.voxelValue(i, j, k)); });
  Scene s;
  s.render.mode = RenderMode::isosurface;
  s.render.iso_value = 40.0 - radius;
  s.render.jitter = false;
  s.image.width = s.image.height = 128;  // 2 pixels per voxel
  lookAlongAxis(s, inside, 1, 64.0);
  Image img = render(inside, s);
  int hit = 0;
  for (const auto& p : img.pixels) hit += p.r > 0.0f || p.g > 0.0f || p.b > 0.0f;
  double measured = std::sqrt(hit / M_PI) / 2.0;  // in voxels
  EXPECT_NEAR(measured, radius, 0.25);
}

TEST(Render, HeadlightShadingIsBrightestFacingTheCamera) {
  Volume v = proceduralVolume({48, 48, 48}, [](int i, int j, int k) {
    return float(30.0 - std::sqrt((i - 23.5) * (i - 23.5) + (j - 23.5) * (j - 23.5) + (k - 23.5) * (k - 23.5)));
  });
  Scene s;
  s.render.mode = RenderMode::isosurface;
  s.render.iso_value = 15.0;  // sphere of radius 15
  s.render.jitter = false;
  s.shading.enabled = true;
  s.tf.color_points = {{-20.0, 1, 1, 1}, {40.0, 1, 1, 1}};
  s.light.color = {1.0, 0.5, 0.25};
  s.image.width = s.image.height = 96;
  lookAlongAxis(s, v, 1, 48.0);
  Image img = render(v, s);
  glm::vec4 centre = img.at(48, 48);
  // N·L = 1 at the centre: colour = c·(ambient + diffuse)·light.
  EXPECT_NEAR(centre.r, 1.0, 0.02);
  EXPECT_NEAR(centre.g, 0.5, 0.01);
  EXPECT_NEAR(centre.b, 0.25, 0.01);
  // Near the rim N·L -> 0: only the ambient term remains.
  glm::vec4 rim = img.at(48 + 29, 48);
  EXPECT_GT(rim.r, 0.19);
  EXPECT_LT(rim.r, 0.6);
}

TEST(Render, PointLightFromTheSideDarkensTheFarSide) {
  Volume v = proceduralVolume({32, 32, 32}, [](int i, int j, int k) {
    return float(20.0 - std::sqrt((i - 15.5) * (i - 15.5) + (j - 15.5) * (j - 15.5) + (k - 15.5) * (k - 15.5)));
  });
  Scene s;
  s.render.mode = RenderMode::isosurface;
  s.render.iso_value = 10.0;
  s.render.jitter = false;
  s.shading.enabled = true;
  s.shading.ambient = 0.0;
  s.shading.diffuse = 1.0;
  s.light.headlight = false;
  s.image.width = s.image.height = 64;
  lookAlongAxis(s, v, 1, 32.0);
  // Light far out on +x. Looking along +y with up +z, screen right is +x.
  s.light.position = glm::dvec3(1000.0, 16.0, 16.0);
  s.tf.color_points = {{-20.0, 1, 1, 1}, {40.0, 1, 1, 1}};
  Image img = render(v, s);
  EXPECT_GT(img.at(32 + 14, 32).r, 0.6f);  // N·L = 0.7 there
  EXPECT_LT(img.at(32 - 14, 32).r, 0.05f);
}

// Clip planes: a texture-space plane x < 0.5 keeps exactly the voxels with index < n/2.
TEST(Render, TextureClipPlaneRemovesExactlyOneSide) {
  const int n = 16;
  Volume v = proceduralVolume({n, 8, 8}, [](int i, int, int) { return float(i); });
  Scene s;
  s.render.step = 1.0;
  s.render.jitter = false;
  s.tf.color_points = {{0.0, 0, 0, 0}, {15.0, 1, 1, 1}};
  s.tf.opacity_points = {{0.0, 1.0}, {15.0, 1.0}};
  s.image.width = s.image.height = 8;
  lookAlongAxis(s, v, 0, 8.0);
  s.render.mode = RenderMode::mip;
  EXPECT_NEAR(render(v, s).at(4, 4).r, 1.0, 1e-3);
  const glm::dvec4 keep_low{1.0, 0.0, 0.0, -0.5};  // keep x_tex < 0.5: voxels 0..7
  s.clip.planes = {keep_low};
  EXPECT_NEAR(render(v, s).at(4, 4).r * 15.0, 7.0, 1e-2);
  // Clipped space is skipped, not stepped through: half the samples. Counted in average
  // mode, which takes every sample (MIP leaves out the bricks that cannot raise its maximum).
  s.render.mode = RenderMode::average;
  RenderStats whole, clipped;
  render(v, s, 1, &clipped);
  s.clip.planes.clear();
  render(v, s, 1, &whole);
  EXPECT_EQ(whole.samples, 64u * 16u);
  EXPECT_EQ(clipped.samples, 64u * 8u);
  s.render.mode = RenderMode::minip;
  s.clip.planes = {{-1.0, 0.0, 0.0, 0.5}};  // keep x_tex > 0.5: voxels 8..15
  EXPECT_NEAR(render(v, s).at(4, 4).r * 15.0, 8.0, 1e-2);
  // Both at once keep nothing: the background shows.
  s.clip.planes = {{1.0, 0.0, 0.0, -0.5}, {-1.0, 0.0, 0.0, 0.5}};
  s.image.background = {0.25, 0.5, 0.75, 1.0};
  glm::vec4 bg = render(v, s).at(4, 4);
  EXPECT_FLOAT_EQ(bg.r, 0.25f);
  EXPECT_FLOAT_EQ(bg.b, 0.75f);
}

TEST(Render, WorldClipPlaneCutsTheSilhouetteAtThePlane) {
  // World box x in [0, 32] (16 voxels of spacing 2, origin at -1 so the box starts at -2... see below).
  Volume v = proceduralVolume({16, 16, 4}, [](int, int, int) { return 1.0f; }, {2.0, 2.0, 2.0});
  v.origin = {1.0, 1.0, 1.0};  // voxel centres at 1, 3, ..., 31: the box spans [0, 32]
  Scene s = constantOpacityScene(1.0);
  s.clip.space = ClipSpace::world;
  s.clip.planes = {{1.0, 0.0, 0.0, -10.0}};  // keep x < 10
  s.image.width = s.image.height = 32;        // 1 pixel per world unit
  lookAlongAxis(s, v, 2, 32.0);
  Image img = render(v, s);
  // Looking along +z with up +y, screen right is -x: pixel px covers x in [31 - px, 32 - px].
  for (int px = 0; px < 32; ++px) {
    double x_centre = 31.5 - px;
    EXPECT_EQ(img.at(px, 16).a > 0.5f, x_centre < 10.0) << "pixel " << px;
  }
}

TEST(Render, AnisotropicSpacingGivesTheRightAspect) {
  Volume v = proceduralVolume({10, 10, 10}, [](int, int, int) { return 1.0f; }, {1.0, 2.0, 1.0});
  Scene s = constantOpacityScene(1.0);
  s.image.width = s.image.height = 40;  // 1 pixel per world unit
  lookAlongAxis(s, v, 2, 40.0);         // screen right -x, up +y
  Image img = render(v, s);
  int width = 0, height = 0;
  for (int x = 0; x < 40; ++x) width += img.at(x, 20).a > 0.5f;
  for (int y = 0; y < 40; ++y) height += img.at(20, y).a > 0.5f;
  EXPECT_EQ(width, 10);
  EXPECT_EQ(height, 20);
}

TEST(Render, DirectionMatrixRotatesThePicture) {
  // A bar along the i axis: 20 voxels long, 2 wide.
  auto bar = [](int i, int j, int) { return (j == 10 || j == 11) && i >= 2 && i < 22 ? 1.0f : 0.0f; };
  Volume v = proceduralVolume({24, 24, 4}, bar);
  Scene s = constantOpacityScene(0.0);
  s.tf.opacity_points = {{0.0, 0.0}, {1.0, 1.0}};
  s.render.mode = RenderMode::mip;
  s.image.width = s.image.height = 48;
  auto extent = [&](const Volume& vol) {
    Scene sc = s;
    lookAlongAxis(sc, vol, 2, 48.0);
    Image img = render(vol, sc);
    int minx = 99, maxx = -1, miny = 99, maxy = -1;
    for (int y = 0; y < 48; ++y)
      for (int x = 0; x < 48; ++x)
        if (img.at(x, y).a > 0.5f) minx = std::min(minx, x), maxx = std::max(maxx, x), miny = std::min(miny, y), maxy = std::max(maxy, y);
    return glm::ivec2(maxx - minx + 1, maxy - miny + 1);
  };
  glm::ivec2 straight = extent(v);
  EXPECT_NEAR(straight.x, 20, 1);  // 1 pixel per world unit
  EXPECT_NEAR(straight.y, 2, 1);
  // Rotate the index axes by 90° about z: i now points along world +y.
  v.direction = glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1));
  glm::ivec2 rotated = extent(v);
  EXPECT_NEAR(rotated.x, 2, 1);
  EXPECT_NEAR(rotated.y, 20, 1);
}

TEST(Render, SameImageWhateverTheThreadCount) {
  Volume v = proceduralVolume({40, 30, 20}, [](int i, int j, int k) { return float((i * 7 + j * 13 + k * 29) % 50); });
  Scene s;
  s.render.jitter = true;
  s.render.frames = 2;
  s.shading.enabled = true;
  s.image.width = 70;
  s.image.height = 50;
  auto one = toRgba8(render(v, s, 1));
  auto two = toRgba8(render(v, s, 2));
  auto many = toRgba8(render(v, s, 7));
  EXPECT_EQ(one, two);
  EXPECT_EQ(one, many);
}

TEST(Render, ProgressiveFramesConvergeToTheFineStepPicture) {
  Volume v = proceduralVolume({32, 32, 32}, [](int i, int j, int k) {
    return float(0.5 + 0.5 * std::sin(i * 0.4) * std::cos(j * 0.3) * std::sin(k * 0.5 + 1.0));
  });
  auto picture = [&](double step, bool jitter, int frames) {
    Scene s;
    s.render.step = step;
    s.render.jitter = jitter;
    s.render.frames = frames;
    s.tf.opacity_points = {{0.0, 0.0}, {1.0, 0.6}};
    s.image.width = s.image.height = 48;
    return toRgba8(render(v, s));
  };
  auto reference = picture(0.05, false, 1);
  double one = psnr(picture(2.0, true, 1), reference);
  double sixteen = psnr(picture(2.0, true, 16), reference);
  EXPECT_GT(sixteen, one + 3.0);
}

TEST(Render, AccumulateFollowsTheLabScheme) {
  // Constant block of normalized value s: A_n = 1 - (1 - w s)^n with w = Δ / largest extent.
  Volume v = proceduralVolume({20, 10, 10}, [](int, int, int) { return 0.5f; });
  Scene s;
  s.render.mode = RenderMode::accumulate;
  s.render.jitter = false;
  s.render.step = 1.0;
  s.tf.range = glm::dvec2(0.0, 1.0);
  s.image.width = s.image.height = 5;
  s.image.background = {0, 0, 0, 0};
  lookAlongAxis(s, v, 0, 5.0);
  double w = 1.0 / 20.0;
  double expected = 1.0 - std::pow(1.0 - w * 0.5, 20);
  glm::vec4 p = render(v, s).at(2, 2);
  EXPECT_NEAR(p.a, expected, 1e-4);
  EXPECT_NEAR(p.r, expected, 1e-4);
}

TEST(Render, JitterStartsDifferPerPixelAndStayInTheUnitInterval) {
  const auto& noise = blueNoise();
  double sum = 0.0;
  for (float x : noise) {
    ASSERT_GE(x, 0.0f);
    ASSERT_LT(x, 1.0f);
    sum += x;
  }
  EXPECT_NEAR(sum / noise.size(), 0.5, 1e-3);
  // Blue noise: neighbouring values differ more than white noise would on average (1/3).
  double neighbour = 0.0;
  for (int y = 0; y < kBlueNoiseSize; ++y)
    for (int x = 0; x < kBlueNoiseSize; ++x)
      neighbour += std::abs(noise[y * 64 + x] - noise[y * 64 + (x + 1) % 64]);
  EXPECT_GT(neighbour / noise.size(), 0.36);
}

TEST(Render, CameraInsideTheVolumeSeesOnlyWhatIsAhead) {
  Volume v = proceduralVolume({20, 20, 20}, [](int i, int, int) { return i < 10 ? 0.0f : 1.0f; });
  Scene s = constantOpacityScene(0.0);
  s.tf.opacity_points = {{0.0, 0.0}, {1.0, 0.3}};
  s.image.width = s.image.height = 8;
  s.camera.position = glm::dvec3(12.0, 9.5, 9.5);
  s.camera.up = glm::dvec3(0, 0, 1);
  s.camera.target = glm::dvec3(0.0, 9.5, 9.5);  // looking toward -x, into the empty half
  // Behind it (x > 12) is never sampled: only ~2.5 units of dense material lie ahead.
  float back = render(v, s).at(4, 4).a;
  EXPECT_GT(back, 0.45f);
  EXPECT_LT(back, 0.7f);
  s.camera.target = glm::dvec3(30.0, 9.5, 9.5);  // ~7.5 units ahead
  float ahead = render(v, s).at(4, 4).a;
  EXPECT_GT(ahead, 0.88f);
  EXPECT_LT(ahead, 0.97f);
}

TEST(Render, DefaultCameraFitsTheWholeVolume) {
  Volume v = proceduralVolume({30, 20, 10}, [](int, int, int) { return 1.0f; }, {1.0, 1.0, 3.0});
  Scene s = constantOpacityScene(1.0);
  s.image.width = 80;
  s.image.height = 60;
  auto covered = [&](const Scene& sc) {
    Image img = render(v, sc);
    int border = 0, inside = 0;
    for (int y = 0; y < img.height; ++y)
      for (int x = 0; x < img.width; ++x) {
        bool on_edge = x == 0 || y == 0 || x == img.width - 1 || y == img.height - 1;
        (on_edge ? border : inside) += img.at(x, y).a > 0.5f;
      }
    return glm::ivec2(border, inside);
  };
  for (Projection projection : {Projection::perspective, Projection::orthographic}) {
    s.camera.projection = projection;
    glm::ivec2 c = covered(s);
    EXPECT_EQ(c.x, 0) << "the volume touches the image border";
    EXPECT_GT(c.y, 80 * 60 / 5) << "the volume is too small in the picture";
  }
  // A view straight down z with no up vector still has a valid frame.
  s.camera.position = glm::dvec3(14.5, 9.5, 200.0);
  EXPECT_GT(covered(s).y, 100);
}

TEST(Sampler, SingleVoxelAxesReadTheirOnlySlice) {
  Volume v = proceduralVolume({4, 3, 1}, [](int i, int j, int) { return float(10 * i + j); });
  VoxelSampler<float> sampler(v);
  EXPECT_FLOAT_EQ(sampler.trilinear({1.5f, 1.0f, 0.0f}), 16.0f);
  EXPECT_FLOAT_EQ(sampler.trilinear({1.5f, 1.0f, 0.4f}), 16.0f);   // clamped to the one slice
  EXPECT_FLOAT_EQ(sampler.trilinear({3.0f, 2.0f, -0.3f}), 32.0f);  // the far corner
  Volume one = proceduralVolume({1, 1, 1}, [](int, int, int) { return 7.0f; });
  EXPECT_FLOAT_EQ(VoxelSampler<float>(one).trilinear({0.3f, -0.2f, 0.1f}), 7.0f);
}
