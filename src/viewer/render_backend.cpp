#include "viewer/render_backend.h"

#include <algorithm>
#include <cstring>
#include <vector>

#include <epoxy/gl.h>
#include <tbb/task_arena.h>

#include "core/error.h"
#include "cpu/simd_sampler.h"
#include "gl/gl_renderer.h"

namespace voxray::viewer {

RendererChoice parseRendererChoice(const std::string& name) {
  if (name == "auto") return RendererChoice::automatic;
  if (name == "gl") return RendererChoice::gl;
  if (name == "cpu") return RendererChoice::cpu;
  throw Error("--renderer: '" + name + "' is not one of auto, gl, cpu");
}

namespace {

std::string glString(GLenum name) {
  const GLubyte* s = glGetString(name);
  return s ? reinterpret_cast<const char*>(s) : "";
}

class GlBackend final : public RenderBackend {
 public:
  explicit GlBackend(std::unique_ptr<GlRenderer> renderer) : RenderBackend(false), gl_(std::move(renderer)) {}
  std::string description() const override { return "OpenGL: " + glString(GL_RENDERER); }
  void setVolume(const Volume& volume) override { gl_->setVolume(volume); }
  void setTransferFunction(const Session& session, const RenderParams& params) override {
    gl_->setTransferFunction(session.table(), params);
  }
  void clear(int width, int height) override { gl_->clearAccumulation(width, height); }
  void addFrame(const Session&, const RenderParams& params, int frame, const GlTile* tile) override {
    if (tile) {
      glEnable(GL_SCISSOR_TEST);
      glScissor(tile->x, tile->y, tile->width, tile->height);
    }
    gl_->addFrame(params, frame);
    if (tile) glDisable(GL_SCISSOR_TEST);
  }
  void finish() override { glFinish(); }
  unsigned sumTexture() const override { return gl_->accumulationTexture(); }

 private:
  std::unique_ptr<GlRenderer> gl_;
};

class CpuBackend final : public RenderBackend {
 public:
  CpuBackend() : RenderBackend(true) {}
  ~CpuBackend() override { glDeleteTextures(1, &texture_); }
  std::string description() const override {
    return "CPU: " + std::to_string(tbb::this_task_arena::max_concurrency()) + " threads, " + simdTargetName();
  }
  // The CPU reads the session's own copy of the volume: nothing to upload.
  void setVolume(const Volume&) override {}
  void setTransferFunction(const Session& session, const RenderParams& params) override {
    // The renderer keeps a reference to the session's volume: rebuilt when that changes.
    if (!cpu_ || volume_revision_ != session.volumeRevision()) {
      cpu_.emplace(session.volume());
      cpu_->prepareForManyFrames();
      volume_revision_ = session.volumeRevision();
    }
    cpu_->setTransferFunction(session.table(), params);
  }
  void clear(int width, int height) override {
    if (!texture_ || width != sum_.width || height != sum_.height) {
      glDeleteTextures(1, &texture_);
      glCreateTextures(GL_TEXTURE_2D, 1, &texture_);
      glTextureStorage2D(texture_, 1, GL_RGBA32F, width, height);
    }
    sum_ = Image(width, height);
    const float zero[4] = {0, 0, 0, 0};
    glClearTexImage(texture_, 0, GL_RGBA, GL_FLOAT, zero);
  }
  void addFrame(const Session&, const RenderParams& params, int frame, const GlTile* tile) override {
    VOXRAY_CHECK(cpu_.has_value());
    // The tile in the Image's top-down rows.
    PixelRect rect{0, 0, sum_.width, sum_.height};
    if (tile) rect = {tile->x, sum_.height - (tile->y + tile->height), tile->x + tile->width, sum_.height - tile->y};
    rect.x0 = std::max(rect.x0, 0), rect.y0 = std::max(rect.y0, 0);
    rect.x1 = std::min(rect.x1, sum_.width), rect.y1 = std::min(rect.y1, sum_.height);
    if (rect.x0 >= rect.x1 || rect.y0 >= rect.y1) return;
    cpu_->addFrame(params, frame, rect, sum_);
    // Upload the rows just rendered, flipped to GL's bottom-up order.
    const int w = rect.x1 - rect.x0, h = rect.y1 - rect.y0;
    staging_.resize(std::size_t(w) * h);
    for (int y = rect.y0; y < rect.y1; ++y)
      std::memcpy(&staging_[std::size_t(rect.y1 - 1 - y) * w], &sum_.at(rect.x0, y), sizeof(glm::vec4) * w);
    glTextureSubImage2D(texture_, 0, rect.x0, sum_.height - rect.y1, w, h, GL_RGBA, GL_FLOAT, staging_.data());
  }
  void finish() override {}  // addFrame returns when the CPU is done
  unsigned sumTexture() const override { return texture_; }

 private:
  std::optional<CpuRenderer> cpu_;
  std::uint64_t volume_revision_ = 0;
  Image sum_;                       // top-down, as the CPU renderer writes it
  std::vector<glm::vec4> staging_;  // one upload, bottom-up
  unsigned texture_ = 0;
};

}  // namespace

std::unique_ptr<RenderBackend> makeGlBackend(std::unique_ptr<GlRenderer> renderer) {
  return std::make_unique<GlBackend>(std::move(renderer));
}

std::unique_ptr<RenderBackend> makeCpuBackend() { return std::make_unique<CpuBackend>(); }

bool isSoftwareGl() {
  std::string renderer = glString(GL_RENDERER);
  std::transform(renderer.begin(), renderer.end(), renderer.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  for (const char* software : {"llvmpipe", "softpipe", "swrast", "software", "swr"})
    if (renderer.find(software) != std::string::npos) return true;
  return false;
}

}  // namespace voxray::viewer
