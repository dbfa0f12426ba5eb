// The OpenGL renderer against the CPU renderer and against closed-form answers,
// through headless EGL (llvmpipe here and in CI; the GPU driver on a GPU machine).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include "core/error.h"
#include "gl/egl_context.h"
#include "gl/gl_renderer.h"
#include "io/load_volume.h"
#include "io/scene_file.h"
#include "test_support.h"

using namespace voxray;
using namespace voxray::test;

namespace {

// One context for the whole suite: creating one costs ~50 ms on llvmpipe.
class Gl : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    try {
      context_ = EglContext::createHeadless().release();
      renderer_ = new GlRenderer();
    } catch (const Error& e) {
      skip_reason_ = e.what();
    }
  }
  static void TearDownTestSuite() {
    delete renderer_;
    delete context_;
    renderer_ = nullptr;
    context_ = nullptr;
  }
  void SetUp() override {
    if (!renderer_) GTEST_SKIP() << "no headless OpenGL 4.5: " << skip_reason_;
  }
  // Uploads the volume and the scene's TF; the parameters to render them with.
  static RenderParams uploadScene(const Volume& v, const Scene& s) {
    TransferTable table = bakeTransferFunction(s.tf, v.range);
    RenderParams params = makeRenderParams(s, v);
    renderer_->setVolume(v);
    renderer_->setTransferFunction(table, params);
    return params;
  }
  static Image renderGl(const Volume& v, const Scene& s) { return renderer_->render(uploadScene(v, s)); }
  // The scene with brick skipping on the GL renderer and the CPU: the same samples (within 0.1 %)
  // and the same picture, where the leaps left out more than `leapt` of the samples taken
  // (against the GL renderer without skipping) and each ray took ten samples or more on average.
  static void expectLeapsMatchTheCpu(const Volume& v, const Scene& s, double leapt) {
    RenderStats cpu_stats;
    auto cpu = toRgba8(render(v, s, 0, &cpu_stats));
    RenderParams params = uploadScene(v, s);
    GlStats gl_stats, unskipped;
    auto gl = toRgba8(renderer_->render(params, &gl_stats));
    params.mode.w = 0;  // no skipping
    renderer_->render(params, &unskipped);
    ASSERT_GT(cpu_stats.samples, std::uint64_t(10 * s.image.width * s.image.height));
    ASSERT_GT(double(unskipped.samples), (1.0 + leapt) * double(gl_stats.samples));
    EXPECT_NEAR(double(gl_stats.samples), double(cpu_stats.samples), 0.001 * double(cpu_stats.samples));
    EXPECT_GE(psnr(cpu, gl), 40.0);
  }
  static inline EglContext* context_ = nullptr;
  static inline GlRenderer* renderer_ = nullptr;
  static inline std::string skip_reason_;
};

Volume blob(ScalarType type) {
  Volume f = proceduralVolume({40, 36, 30}, [](int i, int j, int k) {
    double r2 = (i - 19.5) * (i - 19.5) + (j - 17.5) * (j - 17.5) * 1.3 + (k - 14.5) * (k - 14.5);
    return float(200.0 * std::exp(-r2 / (2 * 9.0 * 9.0)) + 20.0 * std::sin(i * 0.7) * std::cos(k * 0.4));
  });
  if (type == ScalarType::f32) return f;
  Volume v = makeVolume(f.dims, type, f.spacing);
  visitScalarType(type, [&](auto tag) {
    using T = decltype(tag);
    for (std::int64_t n = 0; n < f.voxelCount(); ++n) {
      double x = f.voxels<float>()[n];
      if constexpr (std::is_signed_v<T>) x -= 60.0;  // negative values too
      v.voxels<T>()[n] = T(std::lround(x));
    }
  });
  computeRange(v);
  v.source = "blob";
  return v;
}

}  // namespace

TEST_F(Gl, EveryModeMatchesTheCpu) {
  Volume v = blob(ScalarType::f32);
  for (RenderMode mode : {RenderMode::composite, RenderMode::accumulate, RenderMode::mip, RenderMode::minip,
                          RenderMode::average, RenderMode::isosurface}) {
    for (bool shading : {false, true}) {
      Scene s;
      s.render.mode = mode;
      s.render.iso_value = 120.0;
      s.shading.enabled = shading;
      s.tf.color_points = {{-20, 0.1, 0.2, 0.9}, {100, 0.9, 0.3, 0.2}, {220, 1, 1, 0.8}};
      s.tf.opacity_points = {{0, 0.0}, {220, 0.3}};
      s.clip.planes = {{0.3, 1.0, 0.0, -0.8}};
      s.image.width = 64;
      s.image.height = 48;
      auto cpu = toRgba8(render(v, s));
      auto gl = toRgba8(renderGl(v, s));
      EXPECT_GE(psnr(cpu, gl), 35.0) << renderModeName(mode) << (shading ? " shaded" : "");
    }
  }
}

TEST_F(Gl, EveryVoxelTypeMatchesTheCpu) {
  for (ScalarType type : {ScalarType::u8, ScalarType::i8, ScalarType::u16, ScalarType::i16, ScalarType::u32,
                          ScalarType::i32, ScalarType::f32, ScalarType::f64}) {
    Volume v = blob(type);
    Scene s;
    s.render.mode = RenderMode::mip;
    s.image.width = s.image.height = 40;
    EXPECT_GE(psnr(toRgba8(render(v, s)), toRgba8(renderGl(v, s))), 40.0) << scalarTypeName(type);
    s.render.mode = RenderMode::composite;
    s.render.interpolation = Interpolation::nearest;
    EXPECT_GE(psnr(toRgba8(render(v, s)), toRgba8(renderGl(v, s))), 40.0) << scalarTypeName(type) << " nearest";
  }
}

// The shader's MIP / MinIP stop at the volume's extreme, as the CPU's
// (Render.MipAndMinipStopAtTheVolumesExtremes): kWall + 1 samples per ray where the
// filtered value at the wall's first voxel is exact, kWall + 2 at the latest.
TEST_F(Gl, MipAndMinipStopAtTheVolumesExtremes) {
  for (RenderMode mode : {RenderMode::mip, RenderMode::minip}) {
    WallCase c = wallCase(mode);
    renderer_->setVolume(c.volume);
    renderer_->setTransferFunction(c.table, c.params);
    GlStats stats;
    Image img = renderer_->render(c.params, &stats);
    const std::uint64_t rays = std::uint64_t(img.width * img.height);
    EXPECT_GE(stats.samples, rays * (kWall + 1)) << renderModeName(mode);
    EXPECT_LE(stats.samples, rays * (kWall + 2)) << renderModeName(mode) << ": the ray should stop in the wall";
    for (int py = 0; py < img.height; ++py)
      for (int px = 0; px < img.width; ++px) EXPECT_NEAR(img.at(px, py).r, c.extreme / 100.0f, 2e-3) << renderModeName(mode);
  }
}

// A ray that leaves the brick grid across one face stays in the edge bricks' half-voxel shell
// beyond the last voxel centre, where it still crosses bricks along the other axes: the shader's
// MIP brick walk must go on through them, as the CPU's does. Here rays graze the x = 0 face (a
// fiftieth of a voxel in x a voxel in y), whose voxels are dim except for a bright stretch far
// along y: a ray that leaves the grid at y = 18 (the pixel column at x = 0.375) stays in the
// shell past y = 43. The walk that took the rest of such a ray for one dim brick missed it.
TEST_F(Gl, MipWalksOnThroughTheBricksOfTheEdgeShell) {
  Volume v = proceduralVolume({24, 48, 16}, [](int i, int j, int) { return i == 0 && j >= 32 && j < 44 ? 250.0f : 10.0f; });
  const glm::dmat4 world = v.worldFromIndex();
  Scene s;
  s.render.mode = RenderMode::mip;
  s.render.jitter = false;
  s.tf.range = glm::dvec2(0.0, 250.0);
  s.tf.color_points = {{0.0, 0, 0, 0}, {250.0, 1, 1, 1}};
  s.tf.opacity_points = {{0.0, 1.0}, {250.0, 1.0}};
  s.image.width = 64;
  s.image.height = 16;
  const glm::dvec3 target(world * glm::dvec4(0.0, 24.0, 8.0, 1.0));
  const glm::dvec3 along = glm::normalize(glm::dvec3(world * glm::dvec4(-0.02, 1.0, 0.0, 0.0)));
  s.camera.projection = Projection::orthographic;
  s.camera.target = target;
  s.camera.position = target - 200.0 * along;
  s.camera.up = {0.0, 0.0, 1.0};
  s.camera.ortho_height = 4.0;  // pixels a quarter voxel apart
  const auto cpu = toRgba8(render(v, s));
  int bright = 0;
  for (std::size_t i = 0; i < cpu.size(); i += 4) bright += cpu[i] > 200;
  ASSERT_GT(bright, 10) << "the grazing rays must reach the bright stretch";
  EXPECT_GE(psnr(cpu, toRgba8(renderGl(v, s))), 40.0);
}

// The brick walk of MIP and MinIP takes each sample once at most: the brightest brick's samples
// first, then every other brick's that can pass, never those again. On a checkerboard of 0 and 100
// every brick's range spans 0-100 while the filtered samples between the voxel centres stay inside
// it, so no brick can be left out: with skipping the shader must take exactly the samples it takes
// without, and give the same picture. (Folding the brightest brick's samples a second time costs no
// pixel, only time.) The outer layer is 50, so that no sample clamped at a corner reads 0 or 100
// and stops its ray at the volume's extreme.
TEST_F(Gl, MipAndMinipBrickWalksTakeEachSampleOnce) {
  const std::array<std::int64_t, 3> dims = {40, 36, 30};
  Volume v = proceduralVolume(dims, [&](int i, int j, int k) {
    const bool outer = i == 0 || j == 0 || k == 0 || i == dims[0] - 1 || j == dims[1] - 1 || k == dims[2] - 1;
    return outer ? 50.0f : (i + j + k) % 2 ? 100.0f : 0.0f;
  });
  Scene s;
  s.tf.range = glm::dvec2(0.0, 100.0);
  s.image.width = s.image.height = 24;
  s.camera.position = {-80.0, -60.0, 50.0};  // oblique, so that samples rarely hit a voxel centre
  s.camera.target = {20.0, 18.0, 15.0};
  for (RenderMode mode : {RenderMode::mip, RenderMode::minip}) {
    s.render.mode = mode;
    RenderParams params = uploadScene(v, s);
    GlStats walked, every;
    const auto with_walk = toRgba8(renderer_->render(params, &walked));
    params.mode.w = 0;  // no skipping: every sample of every ray
    const auto without = toRgba8(renderer_->render(params, &every));
    ASSERT_GT(every.samples, std::uint64_t(s.image.width * s.image.height)) << renderModeName(mode);
    EXPECT_EQ(walked.samples, every.samples) << renderModeName(mode);
    EXPECT_EQ(with_walk, without) << renderModeName(mode);
  }
}

// GL composite samples in one loop and shades in another: the sampling loop stops for every
// lane run together with one whose sample shows, wherever each is (docs/RENDERING.md), and each
// lane goes on from there. On noise in a band of the TF, in slabs 15 voxels thick with 17 empty
// voxels between them (the brick of x 16-23 is left out, its apron clear of the noise, which ends
// at x 14), neighbouring rays show at different samples and are stopped on transparent samples
// and on brick skips all the time; each must still take its samples once, in order, as the CPU
// does.
TEST_F(Gl, CompositeLanesStoppedByTheirNeighboursTakeEachSampleOnce) {
  std::mt19937 rng(5);
  std::uniform_int_distribution<int> noise(0, 255);
  Volume v = proceduralVolume({64, 40, 32}, [&](int i, int, int) { return i % 32 >= 15 ? 0.0f : float(noise(rng)); });
  Scene s;
  s.tf.range = glm::dvec2(0.0, 255.0);
  s.tf.opacity_points = {{0.0, 0.0}, {20.0, 0.0}, {30.0, 0.1}, {50.0, 0.1}, {60.0, 0.0}, {255.0, 0.0}};
  s.shading.enabled = true;
  s.render.step = 1.5;  // long enough that a sample before a skipped brick can show
  s.image.width = s.image.height = 40;
  s.camera.position = {-50.0, -40.0, 60.0};
  s.camera.target = {32.0, 20.0, 16.0};
  expectLeapsMatchTheCpu(v, s, 0.1);
}

// A shown sample directly followed by a skipped brick: slabs of 255 at x % 16 in 1 .. 6, zero
// elsewhere, so that bricks x = 8 .. 15 of every 16 hold nothing visible even with their apron
// (voxels 7 .. 16), and with step 2 along the rows the last sample before such a brick shows in
// about half of the rays (jitter sets their phases). The sample after the leap must be taken
// afresh, not the colour of the one before it blended again (the other test's volume rarely has
// a shown sample just before a skip).
TEST_F(Gl, CompositeTakesTheSampleAfterASkippedBrickAfresh) {
  Volume v = proceduralVolume({64, 16, 16}, [](int i, int, int) {
    const int x = i % 16;
    return x >= 1 && x <= 6 ? 255.0f : 0.0f;
  });
  Scene s;
  s.tf.range = glm::dvec2(0.0, 255.0);
  s.tf.opacity_points = {{0.0, 0.0}, {20.0, 0.0}, {30.0, 0.15}, {255.0, 0.15}};
  s.shading.enabled = true;
  s.render.step = 2.0;
  s.image.width = s.image.height = 32;
  lookAlongAxis(s, v, 0, 16.0);
  expectLeapsMatchTheCpu(v, s, 0.25);
}

TEST_F(Gl, BeerLambertThroughConstantBlock) {
  Volume v = proceduralVolume({16, 8, 8}, [](int, int, int) { return 1.0f; });
  Scene s;
  s.tf.opacity_points = {{0.0, 0.05}, {2.0, 0.05}};
  s.tf.unit_distance = 1.0;
  s.render.jitter = false;
  s.render.early_exit = 1.0;
  s.image.background = {0, 0, 0, 0};
  s.image.width = s.image.height = 9;
  lookAlongAxis(s, v, 0, 6.0);
  for (double step : {1.0, 0.5, 0.25}) {
    s.render.step = step;
    EXPECT_NEAR(renderGl(v, s).at(4, 4).a, 1.0 - std::pow(0.95, 16.0), 2e-4) << "step " << step;
  }
}

TEST_F(Gl, ProgressiveFramesAndSampleCountsMatchTheCpu) {
  Volume v = blob(ScalarType::u16);
  Scene s;
  s.render.frames = 4;
  s.image.width = s.image.height = 32;
  RenderParams params = makeRenderParams(s, v);
  TransferTable table = bakeTransferFunction(s.tf, v.range);
  RenderStats cpu_stats;
  auto cpu = toRgba8(renderCpu(v, params, table, 0, &cpu_stats));
  renderer_->setVolume(v);
  renderer_->setTransferFunction(table, params);
  GlStats gl_stats;
  auto gl = toRgba8(renderer_->render(params, &gl_stats));
  EXPECT_GE(psnr(cpu, gl), 40.0);
  EXPECT_NEAR(double(gl_stats.samples), double(cpu_stats.samples), 0.001 * double(cpu_stats.samples));
}

TEST_F(Gl, ExampleScenesMatchTheCpu) {
  for (const auto& entry : std::filesystem::directory_iterator(std::filesystem::path(VOXRAY_SOURCE_DIR) / "examples")) {
    if (entry.path().extension() != ".json" || entry.path().filename().string()[0] == '.') continue;
    Scene s = loadScene(entry.path(), {"image.width=96", "image.height=80"});
    Volume v = loadVolume(s.volume);
    resolveTransferFunction(s.tf);
    double db = psnr(toRgba8(render(v, s)), toRgba8(renderGl(v, s)));
    EXPECT_GE(db, 35.0) << entry.path().filename();
    std::printf("  GL vs CPU %-24s %6.1f dB\n", entry.path().stem().string().c_str(), db);
  }
}

TEST_F(Gl, OversizedVolumeIsRefusedAndThePreviousOneKept) {
  Volume small = blob(ScalarType::u8);
  Scene s;
  s.render.mode = RenderMode::mip;
  s.image.width = s.image.height = 24;
  Image before = renderGl(small, s);
  Volume huge;
  huge.dims = {100000, 1, 1};
  huge.type = ScalarType::u8;
  huge.source = "huge.nrrd";
  huge.data.resize(100000);
  try {
    renderer_->setVolume(huge);
    FAIL() << "a 100000-voxel axis must be refused";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("huge.nrrd"), std::string::npos);
    EXPECT_NE(std::string(e.what()).find("at most"), std::string::npos);
  }
  RenderParams params = makeRenderParams(s, small);
  EXPECT_EQ(toRgba8(renderer_->render(params)), toRgba8(before));
}

TEST_F(Gl, RealBrainMatchesTheCpu) {
  std::filesystem::path path = std::filesystem::path(VOXRAY_SHARED_DATA) / "colin27-brain-0.5mm" / "ch2better.nii.gz";
  if (!std::filesystem::exists(path)) GTEST_SKIP() << "needs " << path << " (../shared/data)";
  Volume v = loadVolume(path);
  for (RenderMode mode : {RenderMode::mip, RenderMode::composite, RenderMode::isosurface}) {
    Scene s;
    s.render.mode = mode;
    s.render.iso_value = 100.0;
    s.shading.enabled = mode != RenderMode::mip;
    s.tf.opacity_points = {{0, 0.0}, {40, 0.0}, {100, 0.3}, {130, 0.8}};
    s.image.width = s.image.height = 64;
    double db = psnr(toRgba8(render(v, s)), toRgba8(renderGl(v, s)));
    std::printf("  GL vs CPU brain %-10s %6.1f dB\n", renderModeName(mode), db);
    EXPECT_GE(db, 35.0) << renderModeName(mode);
  }
}
