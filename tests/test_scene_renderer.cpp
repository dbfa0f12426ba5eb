// SceneRenderer, the one render path of `voxray render` (and its turntables) and the Python
// module: what it keeps from one render to the next must not change the next picture.
#include <gtest/gtest.h>

#include <cmath>

#include "core/image.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "render/scene_renderer.h"
#include "test_support.h"

using namespace voxray;
using namespace voxray::test;

// The CPU brick grid is built at the first render and kept: a second render, with another
// mode, TF and camera, must be the picture a fresh renderer makes, and the picture without
// empty-space skipping (so the kept grid is the volume's, not an empty or stale one).
TEST(SceneRenderer, TheKeptBrickGridGivesTheSamePictureAsAFreshRenderer) {
  const Volume v = proceduralVolume({40, 36, 30}, [](int i, int j, int k) {
    const double r = std::sqrt((i - 14.0) * (i - 14.0) + (j - 18.0) * (j - 18.0) + (k - 15.0) * (k - 15.0));
    return float(std::max(0.0, 100.0 - 8.0 * r));
  });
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
  int lit = 0;
  for (const glm::vec4& p : again.pixels) lit += p.a > 0.1f;
  EXPECT_GT(lit, 50) << "the test scene must show something";
}
