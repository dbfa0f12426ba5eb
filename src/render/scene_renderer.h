#pragma once
// Renders a scene's picture of a volume with the CPU or the OpenGL renderer: the one
// path that `voxray render` and the Python module share, so that both give the same
// image from the same scene. It sits above cpu, gl and io (it resolves preset and LUT
// files of the scene's transfer function) and below the front ends.
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/scene.h"
#include "core/volume.h"
#include "cpu/cpu_renderer.h"

namespace voxray {

enum class RendererKind { cpu, gl };
// "cpu" or "gl"; throws Error naming the choices otherwise.
RendererKind parseRendererKind(const std::string& name);
const char* rendererKindName(RendererKind kind);

class SceneRenderer {
 public:
  // `volume` must outlive the renderer. For gl a headless EGL context is made once, here,
  // and the volume uploaded once; successive renders (a turntable) reuse both. After that a
  // gl renderer reads only the volume's geometry and value range, so the caller may release
  // the voxels (`voxray render` does: the texture then holds the only copy). For cpu one
  // CpuRenderer serves every render, so its brick grid is built once; `pictures`: how many
  // renders will follow (a turntable's frames), and with more than one it is prepared for
  // many frames (CpuRenderer::prepareForManyFrames).
  SceneRenderer(const Volume& volume, RendererKind kind, int threads = 0, int pictures = 1);
  ~SceneRenderer();
  SceneRenderer(const SceneRenderer&) = delete;
  SceneRenderer& operator=(const SceneRenderer&) = delete;

  // The scene's volume.path is not read: the picture is of the volume given above.
  // What the scene's TF file holds that voxray cannot use is added to `warnings`.
  Image render(const Scene& scene, RenderStats* stats = nullptr, std::vector<std::string>* warnings = nullptr);
  RendererKind kind() const { return kind_; }

 private:
  struct Gl;
  const Volume& volume_;
  RendererKind kind_;
  int threads_;
  std::optional<CpuRenderer> cpu_;
  std::unique_ptr<Gl> gl_;
};

}  // namespace voxray
