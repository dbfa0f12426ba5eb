// SceneRenderer, the one render path of `voxray render` (and its turntables) and the Python
// module: what it keeps from one render to the next must not change the next picture.
#include <gtest/gtest.h>

#include <cmath>
#include <optional>
#include <vector>

#include "core/error.h"
#include "core/image.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "render/scene_renderer.h"
#include "test_support.h"

using namespace voxray;
using namespace voxray::test;

namespace {
// A ball of values falling from 100 at its centre (14, 18, 15) to 0 at radius 12.5.
Volume ball() {
  return proceduralVolume({40, 36, 30}, [](int i, int j, int k) {
    const double r = std::sqrt((i - 14.0) * (i - 14.0) + (j - 18.0) * (j - 18.0) + (k - 15.0) * (k - 15.0));
    return float(std::max(0.0, 100.0 - 8.0 * r));
  });
}
// Pixels whose alpha is over 0.1: how much of a picture shows something.
int shownPixels(const Image& image) {
  int shown = 0;
  for (const glm::vec4& p : image.pixels) shown += p.a > 0.1f;
  return shown;
}
}  // namespace

// The CPU brick grid is built at the first render and kept: a second render, with another
// mode, TF and camera, must be the picture a fresh renderer makes, and the picture without
// empty-space skipping (so the kept grid is the volume's, not an empty or stale one).
TEST(SceneRenderer, TheKeptBrickGridGivesTheSamePictureAsAFreshRenderer) {
  const Volume v = ball();
  Scene first = alongTheRows(v, RenderMode::mip);
  Scene second = alongTheRows(v, RenderMode::composite);
  lookAlongAxis(second, v, 2, 40.0);
  second.image.width = second.image.height = 32;
  second.tf.opacity_points = {{0.0, 0.0}, {40.0, 0.0}, {100.0, 0.6}};  // the outer shell is empty
  SceneRenderer kept(v, RendererKind::cpu);
  kept.render(first);
  RenderStats stats;
  const Image again = kept.render(second, &stats);
  const Image fresh = SceneRenderer(v, RendererKind::cpu).render(second);
  ASSERT_EQ(again.pixels.size(), fresh.pixels.size());
  EXPECT_TRUE(again.pixels == fresh.pixels) << "the second render differs from a fresh renderer's";

  RenderParams params = makeRenderParams(second, v);
  params.mode.w = 0;  // no skipping: every sample
  RenderStats all;
  const Image unskipped = renderCpu(v, params, bakeTransferFunction(second.tf, v.range), 0, &all);
  EXPECT_GT(psnr(toRgba8(again), toRgba8(unskipped)), 60.0);
  EXPECT_LT(stats.samples, all.samples) << "the kept grid let the renderer skip nothing";
  EXPECT_GT(shownPixels(again), 50) << "the test scene must show something";
}

// A gl renderer needs the voxels only while it is made (`voxray render` releases them then):
// with its volume's voxels released after, it renders the picture of one whose volume kept
// them, for a second scene too. Were the volume read again at a render, the released one would
// find no voxels there (uploading them again at each render crashes this test).
TEST(SceneRenderer, GlReadsTheVoxelsOnlyWhileItIsMade) {
  const Volume v = ball();
  Scene first = alongTheRows(v, RenderMode::composite);
  Scene second = alongTheRows(v, RenderMode::mip);
  lookAlongAxis(second, v, 2, 40.0);
  std::optional<SceneRenderer> kept;
  try {
    kept.emplace(v, RendererKind::gl);
  } catch (const Error& e) {
    GTEST_SKIP() << "no headless OpenGL 4.5: " << e.what();
  }
  std::vector<Image> kept_pictures, released_pictures;
  for (const Scene* s : {&first, &second}) kept_pictures.push_back(kept->render(*s));
  kept.reset();  // one EGL context at a time
  Volume released = v;
  SceneRenderer renderer(released, RendererKind::gl);
  released.data = VoxelStorage();
  for (const Scene* s : {&first, &second}) released_pictures.push_back(renderer.render(*s));
  for (int i = 0; i < 2; ++i) {
    EXPECT_TRUE(released_pictures[i].pixels == kept_pictures[i].pixels) << "scene " << i;
    EXPECT_GT(shownPixels(released_pictures[i]), 50) << "scene " << i << " must show something";
  }
}
