#pragma once
// A headless OpenGL 4.5 core context through EGL: Mesa's surfaceless platform (llvmpipe
// with no GPU, the GPU driver where there is one), falling back to the default display.
#include <memory>

namespace voxray {

class EglContext {
 public:
  // Creates the context and makes it current on this thread. Throws Error with what
  // failed (no EGL display, no GL 4.5 core, ...).
  static std::unique_ptr<EglContext> createHeadless();
  ~EglContext();
  EglContext(const EglContext&) = delete;
  EglContext& operator=(const EglContext&) = delete;

 private:
  EglContext() = default;
  void* display_ = nullptr;
  void* context_ = nullptr;
};

}  // namespace voxray
