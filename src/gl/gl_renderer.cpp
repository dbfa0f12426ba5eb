#include "gl/gl_renderer.h"

#include <algorithm>
#include <chrono>
#include <map>
#include <string>
#include <vector>

#include <epoxy/gl.h>

#include "core/blue_noise.h"
#include "core/empty_space.h"
#include "core/error.h"
#include "core/memory_budget.h"
#include "gl/gl_program.h"
#include "gl/shaders.h"

namespace voxray {

namespace {

// How a voxel type is stored on the GPU: a normalized 8/16-bit format where it fits
// (signed data shifted to unsigned so that every value, -32768 included, is exact),
// 32-bit float otherwise. data = texel * scale + offset.
struct TextureFormat {
  GLenum internal_format, format, type;
  float scale, offset;
};

TextureFormat textureFormatOf(ScalarType type) {
  switch (type) {
    case ScalarType::u8: return {GL_R8, GL_RED, GL_UNSIGNED_BYTE, 255.0f, 0.0f};
    case ScalarType::i8: return {GL_R8, GL_RED, GL_UNSIGNED_BYTE, 255.0f, -128.0f};
    case ScalarType::u16: return {GL_R16, GL_RED, GL_UNSIGNED_SHORT, 65535.0f, 0.0f};
    case ScalarType::i16: return {GL_R16, GL_RED, GL_UNSIGNED_SHORT, 65535.0f, -32768.0f};
    default: return {GL_R32F, GL_RED, GL_FLOAT, 1.0f, 0.0f};
  }
}

// The voxels as the texture format wants them; empty when they can be uploaded as they are.
std::vector<std::byte> convertForUpload(const Volume& v) {
  std::vector<std::byte> out;
  std::size_t n = std::size_t(v.voxelCount());
  // The converted copy is held beside the volume: both must fit the memory budget.
  const std::size_t copy = v.type == ScalarType::i8 ? n : v.type == ScalarType::i16 ? 2 * n
                           : v.type == ScalarType::u32 || v.type == ScalarType::i32 || v.type == ScalarType::f64 ? 4 * n
                                                                                                                 : 0;
  if (const std::string over = overBudget(std::uint64_t(v.byteCount()) + copy); copy > 0 && !over.empty())
    throw fileError(v.source, "and its converted copy for the GPU " + over);
  if (v.type == ScalarType::i8) {
    out.resize(n);
    auto* dst = reinterpret_cast<std::uint8_t*>(out.data());
    const auto* src = v.voxels<std::int8_t>();
    for (std::size_t i = 0; i < n; ++i) dst[i] = std::uint8_t(int(src[i]) + 128);
  } else if (v.type == ScalarType::i16) {
    out.resize(n * 2);
    auto* dst = reinterpret_cast<std::uint16_t*>(out.data());
    const auto* src = v.voxels<std::int16_t>();
    for (std::size_t i = 0; i < n; ++i) dst[i] = std::uint16_t(int(src[i]) + 32768);
  } else if (v.type == ScalarType::u32 || v.type == ScalarType::i32 || v.type == ScalarType::f64) {
    out.resize(n * 4);
    auto* dst = reinterpret_cast<float*>(out.data());
    visitScalarType(v.type, [&](auto tag) {
      using T = decltype(tag);
      const T* src = v.voxels<T>();
      for (std::size_t i = 0; i < n; ++i) dst[i] = float(src[i]);
    });
  }
  return out;
}

GLuint makeTransferTexture() {
  GLuint tex = 0;
  glCreateTextures(GL_TEXTURE_2D, 1, &tex);
  glTextureStorage2D(tex, 1, GL_RGBA32F, TransferTable::kSize, 1);
  glTextureParameteri(tex, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glTextureParameteri(tex, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glTextureParameteri(tex, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glTextureParameteri(tex, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
  return tex;
}

// The ray-marching program for one mode and kind of volume texture (raymarch.frag,
// "compiled once for each mode"), with the locations of its plain uniforms.
struct MarchProgram {
  GLuint id = 0;
  GLint frame = -1, scale = -1, offset = -1;
};

MarchProgram compileMarchProgram(int mode, bool float_volume) {
  std::string source = shaders::raymarch_frag;
  const std::size_t after_version = source.find('\n') + 1;  // #version must stay the first line
  source.insert(after_version, "#define VOXRAY_MODE " + std::to_string(mode) + "\n#define VOXRAY_FLOAT_VOLUME " +
                                   (float_volume ? "1" : "0") + "\n");
  MarchProgram p;
  p.id = linkGlProgram(shaders::fullscreen_vert, source.c_str(), "ray-marching");
  p.frame = glGetUniformLocation(p.id, "u_frame");
  p.scale = glGetUniformLocation(p.id, "u_valueScale");
  p.offset = glGetUniformLocation(p.id, "u_valueOffset");
  return p;
}

}  // namespace

struct GlRenderer::State {
  std::map<std::pair<int, bool>, MarchProgram> programs;  // by (mode, float texture), built on first use
  GLuint vao = 0, params_buffer = 0, sample_buffer = 0;
  GLuint volume = 0, tf = 0, tf_step = 0, noise = 0, occupancy = 0, brick_range = 0;
  BrickGrid bricks;  // of the current volume, for the occupancy of each TF
  GLuint framebuffer = 0, color = 0;
  int width = 0, height = 0, frames = 0;
  TextureFormat format{};

  const MarchProgram& programFor(int mode, bool float_volume) {
    auto [it, added] = programs.try_emplace({mode, float_volume});
    if (added) {
      try {
        it->second = compileMarchProgram(mode, float_volume);
      } catch (...) {
        programs.erase(it);
        throw;
      }
    }
    return it->second;
  }
};

GlRenderer::GlRenderer() : state_(std::make_unique<State>()) {
  State& s = *state_;
  if (epoxy_gl_version() < 45) throw Error("OpenGL: version 4.5 is required, the context has " +
                                           std::to_string(epoxy_gl_version() / 10) + "." +
                                           std::to_string(epoxy_gl_version() % 10));
  s.programFor(kModeComposite, false);  // the common one now, and a broken shader fails here
  glCreateVertexArrays(1, &s.vao);
  glCreateBuffers(1, &s.params_buffer);
  glNamedBufferStorage(s.params_buffer, sizeof(RenderParams), nullptr, GL_DYNAMIC_STORAGE_BIT);
  s.tf = makeTransferTexture();
  s.tf_step = makeTransferTexture();
  glCreateTextures(GL_TEXTURE_2D, 1, &s.noise);
  glTextureStorage2D(s.noise, 1, GL_R32F, kBlueNoiseSize, kBlueNoiseSize);
  glTextureSubImage2D(s.noise, 0, 0, 0, kBlueNoiseSize, kBlueNoiseSize, GL_RED, GL_FLOAT, blueNoise().data());
}

GlRenderer::~GlRenderer() {
  State& s = *state_;
  GLuint textures[] = {s.volume, s.tf, s.tf_step, s.noise, s.color, s.occupancy, s.brick_range};
  glDeleteTextures(7, textures);
  GLuint buffers[] = {s.params_buffer, s.sample_buffer};
  glDeleteBuffers(2, buffers);
  glDeleteFramebuffers(1, &s.framebuffer);
  glDeleteVertexArrays(1, &s.vao);
  for (auto& [key, program] : s.programs) glDeleteProgram(program.id);
}

void GlRenderer::setVolume(const Volume& volume) {
  State& s = *state_;
  GLint max_size = 0;
  glGetIntegerv(GL_MAX_3D_TEXTURE_SIZE, &max_size);
  for (int a = 0; a < 3; ++a)
    if (volume.dims[a] > max_size)
      throw fileError(volume.source, "is " + std::to_string(volume.dims[a]) + " voxels along axis " + std::to_string(a) +
                                         "; this OpenGL allows at most " + std::to_string(max_size) +
                                         " (use --renderer cpu)");
  TextureFormat format = textureFormatOf(volume.type);
  std::vector<std::byte> converted = convertForUpload(volume);
  const void* pixels = converted.empty() ? volume.data.data() : converted.data();
  while (glGetError() != GL_NO_ERROR) {
  }
  GLuint tex = 0;
  glCreateTextures(GL_TEXTURE_3D, 1, &tex);
  glTextureStorage3D(tex, 1, format.internal_format, GLsizei(volume.dims[0]), GLsizei(volume.dims[1]),
                     GLsizei(volume.dims[2]));
  glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
  glTextureSubImage3D(tex, 0, 0, 0, 0, GLsizei(volume.dims[0]), GLsizei(volume.dims[1]), GLsizei(volume.dims[2]),
                      format.format, format.type, pixels);
  GLenum error = glGetError();
  if (error != GL_NO_ERROR) {
    glDeleteTextures(1, &tex);
    throw fileError(volume.source, error == GL_OUT_OF_MEMORY
                                       ? "does not fit in GPU memory (use --renderer cpu)"
                                       : "cannot be uploaded as a 3D texture (GL error " + std::to_string(error) + ")");
  }
  for (GLenum wrap : {GL_TEXTURE_WRAP_S, GL_TEXTURE_WRAP_T, GL_TEXTURE_WRAP_R})
    glTextureParameteri(tex, wrap, GL_CLAMP_TO_EDGE);  // "clamped at the border"
  glDeleteTextures(1, &s.volume);
  s.volume = tex;
  s.format = format;
  s.bricks = buildBrickGrid(volume);
  glDeleteTextures(1, &s.occupancy);
  glCreateTextures(GL_TEXTURE_3D, 1, &s.occupancy);
  glTextureStorage3D(s.occupancy, 1, GL_R8UI, s.bricks.bricks.x, s.bricks.bricks.y, s.bricks.bricks.z);
  glDeleteTextures(1, &s.brick_range);
  glCreateTextures(GL_TEXTURE_3D, 1, &s.brick_range);
  glTextureStorage3D(s.brick_range, 1, GL_RG32F, s.bricks.bricks.x, s.bricks.bricks.y, s.bricks.bricks.z);
  glTextureSubImage3D(s.brick_range, 0, 0, 0, 0, s.bricks.bricks.x, s.bricks.bricks.y, s.bricks.bricks.z, GL_RG,
                      GL_FLOAT, s.bricks.range.data());
  // Both are read with texelFetch only; an integer texture is incomplete (reads 0)
  // under the default mipmap filter.
  for (GLuint tex_name : {s.occupancy, s.brick_range}) {
    glTextureParameteri(tex_name, GL_TEXTURE_MIN_FILTER, GL_NEAREST);
    glTextureParameteri(tex_name, GL_TEXTURE_MAG_FILTER, GL_NEAREST);
  }
}

void GlRenderer::setTransferFunction(const TransferTable& table, const RenderParams& params) {
  State& s = *state_;
  TransferTable corrected = opacityCorrected(table, params.dims.w, params.tfRange.w);
  glTextureSubImage2D(s.tf, 0, 0, 0, TransferTable::kSize, 1, GL_RGBA, GL_FLOAT, table.rgba.data());
  glTextureSubImage2D(s.tf_step, 0, 0, 0, TransferTable::kSize, 1, GL_RGBA, GL_FLOAT, corrected.rgba.data());
  if (s.occupancy) {
    std::vector<std::uint8_t> occupied = occupancy(s.bricks, table, params);
    glPixelStorei(GL_UNPACK_ALIGNMENT, 1);
    glTextureSubImage3D(s.occupancy, 0, 0, 0, 0, s.bricks.bricks.x, s.bricks.bricks.y, s.bricks.bricks.z,
                        GL_RED_INTEGER, GL_UNSIGNED_BYTE, occupied.data());
  }
}

void GlRenderer::clearAccumulation(int width, int height) {
  State& s = *state_;
  if (width != s.width || height != s.height || !s.framebuffer) {
    GLint max_size = 0;
    glGetIntegerv(GL_MAX_TEXTURE_SIZE, &max_size);
    if (width > max_size || height > max_size)
      throw Error("OpenGL: an image of " + std::to_string(width) + "x" + std::to_string(height) +
                  " exceeds this OpenGL's limit of " + std::to_string(max_size));
    glDeleteFramebuffers(1, &s.framebuffer);
    glDeleteTextures(1, &s.color);
    glDeleteBuffers(1, &s.sample_buffer);
    glCreateTextures(GL_TEXTURE_2D, 1, &s.color);
    glTextureStorage2D(s.color, 1, GL_RGBA32F, width, height);
    glCreateFramebuffers(1, &s.framebuffer);
    glNamedFramebufferTexture(s.framebuffer, GL_COLOR_ATTACHMENT0, s.color, 0);
    glCreateBuffers(1, &s.sample_buffer);
    glNamedBufferStorage(s.sample_buffer, GLsizeiptr(width) * height * sizeof(GLuint), nullptr,
                         GL_DYNAMIC_STORAGE_BIT | GL_MAP_READ_BIT);
    s.width = width;
    s.height = height;
  }
  const float zero[4] = {0, 0, 0, 0};
  glClearNamedFramebufferfv(s.framebuffer, GL_COLOR, 0, zero);
  const GLuint zero_count = 0;
  glClearNamedBufferData(s.sample_buffer, GL_R32UI, GL_RED_INTEGER, GL_UNSIGNED_INT, &zero_count);
  s.frames = 0;
}

void GlRenderer::addFrame(const RenderParams& params, int frame) {
  State& s = *state_;
  VOXRAY_CHECK(s.volume != 0 && s.framebuffer != 0);
  VOXRAY_CHECK(params.image.x == s.width && params.image.y == s.height);
  // Before any state changes: the first frame of a mode compiles its program, which may throw.
  const MarchProgram& program = s.programFor(params.mode.x, s.format.internal_format == GL_R32F);
  glNamedBufferSubData(s.params_buffer, 0, sizeof(RenderParams), &params);
  GLint filter = params.mode.y == kInterpNearest ? GL_NEAREST : GL_LINEAR;
  glTextureParameteri(s.volume, GL_TEXTURE_MIN_FILTER, filter);
  glTextureParameteri(s.volume, GL_TEXTURE_MAG_FILTER, filter);

  glBindFramebuffer(GL_FRAMEBUFFER, s.framebuffer);
  glViewport(0, 0, s.width, s.height);
  glDisable(GL_DEPTH_TEST);
  glEnable(GL_BLEND);
  glBlendFunc(GL_ONE, GL_ONE);  // frames add up; the mean is taken when reading
  glUseProgram(program.id);
  glUniform1i(program.frame, frame);
  glUniform1f(program.scale, s.format.scale);
  glUniform1f(program.offset, s.format.offset);
  glBindBufferBase(GL_UNIFORM_BUFFER, 0, s.params_buffer);
  glBindBufferBase(GL_SHADER_STORAGE_BUFFER, 1, s.sample_buffer);
  glBindTextureUnit(0, s.volume);
  glBindTextureUnit(1, s.tf);
  glBindTextureUnit(2, s.tf_step);
  glBindTextureUnit(3, s.noise);
  glBindTextureUnit(4, s.occupancy);
  glBindTextureUnit(5, s.brick_range);
  glBindVertexArray(s.vao);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glMemoryBarrier(GL_SHADER_STORAGE_BARRIER_BIT);
  glDisable(GL_BLEND);
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  ++s.frames;
}

int GlRenderer::accumulatedFrames() const { return state_->frames; }
unsigned GlRenderer::accumulationTexture() const { return state_->color; }

Image GlRenderer::render(const RenderParams& params, GlStats* stats) {
  State& s = *state_;
  auto start = std::chrono::steady_clock::now();
  const int frames = params.march.y != 0.0f ? std::max(1, params.image.z) : 1;
  clearAccumulation(params.image.x, params.image.y);
  for (int f = 0; f < frames; ++f) addFrame(params, f);
  // Read straight into the image (no second copy of it), then put the rows top-down.
  Image image(s.width, s.height);
  glGetTextureImage(s.color, 0, GL_RGBA, GL_FLOAT, GLsizei(image.pixels.size() * sizeof(glm::vec4)),
                    image.pixels.data());
  // The samples summed from the mapped buffer rather than from a copy, which beside the image
  // added 4 bytes a pixel to the peak (4 MiB at 1024²).
  std::uint64_t samples = 0;
  if (stats) {
    glMemoryBarrier(GL_BUFFER_UPDATE_BARRIER_BIT);  // the shaders' counts, for a read through a mapping
    const std::size_t pixels = std::size_t(s.width) * s.height;
    const auto* counts = static_cast<const GLuint*>(
        glMapNamedBufferRange(s.sample_buffer, 0, GLsizeiptr(pixels * sizeof(GLuint)), GL_MAP_READ_BIT));
    if (counts) {
      for (std::size_t i = 0; i < pixels; ++i) samples += counts[i];
      glUnmapNamedBuffer(s.sample_buffer);
    }
  }
  GLenum error = glGetError();
  if (error != GL_NO_ERROR) throw Error("OpenGL: rendering failed (GL error " + std::to_string(error) + ")");
  const std::size_t w = std::size_t(s.width);
  for (int y = 0; y < s.height / 2; ++y)  // GL rows run bottom-up; ours top-down
    std::swap_ranges(image.pixels.begin() + std::ptrdiff_t(y * w), image.pixels.begin() + std::ptrdiff_t((y + 1) * w),
                     image.pixels.begin() + std::ptrdiff_t((s.height - 1 - y) * w));
  for (glm::vec4& pixel : image.pixels) pixel /= float(frames);
  if (stats) {
    stats->ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    stats->samples = samples;
  }
  return image;
}

}  // namespace voxray
