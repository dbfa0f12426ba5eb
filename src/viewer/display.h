#pragma once
// The display pass: shows the renderer's accumulation target (a sum of frames) divided by
// the frame count in the window, scaled to fill it. Also reads the target back as an
// Image for screenshots. Needs the window's OpenGL 4.5 context to be current.
#include "core/image.h"

namespace voxray::viewer {

// What the accumulation target holds. A pass in progress is rendered tile by tile
// (square tiles in row-major order from the top), so the pixels of the first
// `tiles_done` tiles hold one frame more than the others.
struct DisplaySource {
  unsigned sum = 0;          // RGBA32F texture: sum of premultiplied frames
  int frames = 0;            // complete frames in every pixel
  int tile_size = 1, tiles_x = 1, tiles_y = 1, tiles_done = 0;
  unsigned preview = 0;      // shown where no frame has landed yet (0: none)
};

class DisplayPass {
 public:
  DisplayPass();  // compiles the shaders; throws Error on failure
  ~DisplayPass();
  DisplayPass(const DisplayPass&) = delete;
  DisplayPass& operator=(const DisplayPass&) = delete;

  // Draws the mean over the whole framebuffer of width x height; transparent parts show
  // a checkerboard.
  void draw(const DisplaySource& source, int width, int height);

  // Keeps a copy of `texture` (RGBA32F, width x height, holding one frame) as the preview
  // that fills in the tiles a new full-resolution pass has not reached yet.
  void keepPreview(unsigned texture, int width, int height);
  unsigned preview() const { return preview_; }

 private:
  unsigned program_ = 0, vao_ = 0, sampler_ = 0, preview_ = 0;
  int preview_width_ = 0, preview_height_ = 0;
};

// The mean of the `frames` frames summed in `texture` (width x height, GL's bottom-up
// rows), flipped to an Image's top-down rows, exactly as GlRenderer::render reads it.
Image readAccumulation(unsigned texture, int width, int height, int frames);

}  // namespace voxray::viewer
