#include "render/scene_renderer.h"

#include "core/error.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "gl/egl_context.h"
#include "gl/gl_renderer.h"
#include "io/scene_file.h"

namespace voxray {

RendererKind parseRendererKind(const std::string& name) {
  if (name == "cpu") return RendererKind::cpu;
  if (name == "gl") return RendererKind::gl;
  throw Error("renderer '" + name + "': expected 'cpu' or 'gl'");
}

const char* rendererKindName(RendererKind kind) { return kind == RendererKind::gl ? "gl" : "cpu"; }

struct SceneRenderer::Gl {
  std::unique_ptr<EglContext> context = EglContext::createHeadless();  // before the renderer's GL objects
  GlRenderer renderer;
};

SceneRenderer::SceneRenderer(const Volume& volume, RendererKind kind, int threads, int pictures)
    : volume_(volume), kind_(kind), threads_(threads) {
  if (kind_ == RendererKind::gl) {
    gl_ = std::make_unique<Gl>();
    gl_->renderer.setVolume(volume_);
  } else {
    cpu_.emplace(volume_);
    if (pictures > 1) cpu_->prepareForManyFrames(threads_);
  }
}

SceneRenderer::~SceneRenderer() = default;

Image SceneRenderer::render(const Scene& scene_in, RenderStats* stats, std::vector<std::string>* warnings) {
  Scene scene = scene_in;
  resolveTransferFunction(scene.tf, warnings);
  TransferTable table = bakeTransferFunction(scene.tf, volume_.range);
  RenderParams params = makeRenderParams(scene, volume_, warnings);
  // The kept CpuRenderer: a new one per render rebuilt the brick grid, ~0.11 s of every
  // turntable frame of the 0.5 mm brain (iso: 245 -> 130 ms a frame, 2 threads).
  if (cpu_) return renderCpu(*cpu_, params, table, threads_, stats);
  gl_->renderer.setTransferFunction(table, params);
  GlStats gl_stats;
  Image image = gl_->renderer.render(params, &gl_stats);
  if (stats) *stats = RenderStats{gl_stats.ms, gl_stats.samples, 1};
  return image;
}

}  // namespace voxray
