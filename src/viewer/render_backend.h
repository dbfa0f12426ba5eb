#pragma once
// What the viewer renders with: the OpenGL renderer, or the CPU renderer with its sum
// uploaded to a texture. On a software OpenGL (Mesa's llvmpipe) the CPU renderer is
// several times faster at every image size (measured on the chest CT: 100x75 in 11 ms on
// the CPU against 96 ms on llvmpipe; 400x300 in 284 ms against 1524 ms), so the viewer
// picks it there by default; a hardware GPU keeps the GL renderer.
//
// Both accumulate frames into an RGBA32F texture in GL's bottom-up row order, which the
// display pass shows and screenshots read back; the Refiner drives either the same way.
#include <memory>
#include <optional>
#include <string>

#include "core/image.h"
#include "core/render_params.h"
#include "core/volume.h"
#include "cpu/cpu_renderer.h"
#include "viewer/session.h"

namespace voxray {
class GlRenderer;
}

namespace voxray::viewer {

enum class RendererChoice { automatic = 0, gl = 1, cpu = 2 };
// "auto", "gl" or "cpu" (the --renderer option of `voxray view`); throws Error otherwise.
RendererChoice parseRendererChoice(const std::string& name);

// A tile of the image in GL's bottom-up pixel coordinates (as glScissor takes it).
struct GlTile {
  int x, y, width, height;
};

class RenderBackend {
 public:
  virtual ~RenderBackend() = default;
  // For the panels: which renderer and on what.
  virtual std::string description() const = 0;
  bool isCpu() const { return cpu_; }
  // Takes a volume before the session adopts it; throws Error (keeping the previous
  // volume) when this renderer cannot hold it.
  virtual void setVolume(const Volume& volume) = 0;
  // The session's TF, with the opacity correction for params' step.
  virtual void setTransferFunction(const Session& session, const RenderParams& params) = 0;
  // Empties the accumulation target and sizes it width x height.
  virtual void clear(int width, int height) = 0;
  // Adds frame `frame` for the whole image, or only for `tile`.
  virtual void addFrame(const Session& session, const RenderParams& params, int frame, const GlTile* tile) = 0;
  // Waits until the work issued so far is done (so that timings measure it).
  virtual void finish() = 0;
  // The accumulation target: RGBA32F, sum of premultiplied frames, bottom-up rows.
  virtual unsigned sumTexture() const = 0;

 protected:
  explicit RenderBackend(bool cpu) : cpu_(cpu) {}

 private:
  bool cpu_;
};

// The GL renderer's own target and scissored draws. Needs a current 4.5 context.
std::unique_ptr<RenderBackend> makeGlBackend(std::unique_ptr<GlRenderer> renderer);
// The CPU renderer on every hardware thread, uploading what each call rendered.
std::unique_ptr<RenderBackend> makeCpuBackend();

// Whether the current context's OpenGL is a software rasterizer (llvmpipe, softpipe,
// swrast...), from GL_RENDERER.
bool isSoftwareGl();

}  // namespace voxray::viewer
