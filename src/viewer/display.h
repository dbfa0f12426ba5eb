#pragma once
// The display pass: shows the renderer's accumulation target (a sum of frames) divided by
// the frame count in the window, scaled to fill it. Also reads the target back as an
// Image for screenshots. Needs the window's OpenGL 4.5 context to be current.
#include "core/image.h"

namespace voxray::viewer {

class DisplayPass {
 public:
  DisplayPass();  // compiles the shaders; throws Error on failure
  ~DisplayPass();
  DisplayPass(const DisplayPass&) = delete;
  DisplayPass& operator=(const DisplayPass&) = delete;

  // Draws `texture` (RGBA32F sum of `frames` premultiplied frames) over the whole
  // framebuffer of width x height; transparent parts show a checkerboard.
  void draw(unsigned texture, int frames, int width, int height);

 private:
  unsigned program_ = 0, vao_ = 0, sampler_ = 0;
  int scale_location_ = -1, viewport_location_ = -1;
};

// The mean of the `frames` frames summed in `texture` (width x height, GL's bottom-up
// rows), flipped to an Image's top-down rows, exactly as GlRenderer::render reads it.
Image readAccumulation(unsigned texture, int width, int height, int frames);

}  // namespace voxray::viewer
