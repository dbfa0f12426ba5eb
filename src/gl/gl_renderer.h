#pragma once
// The OpenGL ray marcher (GLSL 4.50): the same contract, parameter block, baked TF and
// blue noise as the CPU marcher. Needs a current OpenGL 4.5 core context (an EglContext
// headless, or the viewer's window). No ImGui, no windowing here.
#include <cstdint>
#include <memory>

#include "core/image.h"
#include "core/render_params.h"
#include "core/transfer_function.h"
#include "core/volume.h"

namespace voxray {

struct GlStats {
  double ms = 0.0;
  std::uint64_t samples = 0;
};

class GlRenderer {
 public:
  GlRenderer();  // compiles the shaders; throws Error on failure
  ~GlRenderer();
  GlRenderer(const GlRenderer&) = delete;
  GlRenderer& operator=(const GlRenderer&) = delete;

  // Uploads the volume as a 3D texture that keeps its precision (8 and 16-bit data stay
  // 8 and 16-bit). Throws Error (and keeps the previous volume) when it exceeds the GL
  // texture size limit or GPU memory.
  void setVolume(const Volume& volume);
  // Uploads the raw table, its copy corrected for the step of `params`, and the brick
  // occupancy for empty-space skipping under this TF and mode. Call after setVolume,
  // and again whenever the TF, mode, step or iso value changes.
  void setTransferFunction(const TransferTable& table, const RenderParams& params);

  // Progressive rendering into an internal float target of params.image size:
  // clearAccumulation, then addFrame for frame 0, 1, 2, ...; the result is the mean.
  void clearAccumulation(int width, int height);
  void addFrame(const RenderParams& params, int frame);
  int accumulatedFrames() const;
  unsigned accumulationTexture() const;  // GL texture name: premultiplied RGBA sum

  // Headless convenience: all params.image.z frames (1 when jitter is off), read back.
  Image render(const RenderParams& params, GlStats* stats = nullptr);

 private:
  struct State;
  std::unique_ptr<State> state_;
};

}  // namespace voxray
