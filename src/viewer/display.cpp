#include "viewer/display.h"

#include <string>
#include <vector>

#include <epoxy/gl.h>

#include "core/error.h"
#include "gl/gl_program.h"

namespace voxray::viewer {

namespace {

// A full-screen triangle; texture coordinates come from the fragment position, so the
// accumulation target (whatever its resolution) is stretched over the whole window.
const char* kVertex = R"(#version 450 core
void main() {
  vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
  gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
)";

// GL's bottom-up rows on both sides: the renderer's row 0 is the image's bottom, as is the
// window's, so a straight lookup is upright. The colour is premultiplied, so showing it
// over a checkerboard is C + (1 - A) * checker.
const char* kFragment = R"(#version 450 core
layout(binding = 0) uniform sampler2D u_sum;
layout(binding = 1) uniform sampler2D u_preview;
uniform vec2 u_viewport;   // framebuffer size in pixels
uniform int u_frames;      // complete frames in every pixel of u_sum
uniform ivec4 u_tiles;     // x: tile size (pixels), y: tiles across, z: tiles down, w: tiles done
uniform bool u_hasPreview;
layout(location = 0) out vec4 o_color;
void main() {
  vec2 uv = gl_FragCoord.xy / u_viewport;
  // Which tile of the pass in progress this pixel lies in (tiles count from the top row).
  ivec2 texel = ivec2(uv * vec2(textureSize(u_sum, 0)));
  ivec2 tile = texel / u_tiles.x;
  int index = (u_tiles.z - 1 - tile.y) * u_tiles.y + tile.x;
  int count = u_frames + (index < u_tiles.w ? 1 : 0);
  vec4 c = vec4(0.0);
  if (count > 0) c = texture(u_sum, uv) / float(count);
  else if (u_hasPreview) c = texture(u_preview, uv);
  ivec2 cell = ivec2(gl_FragCoord.xy) / 12;
  float checker = ((cell.x + cell.y) & 1) == 0 ? 0.22 : 0.30;
  o_color = vec4(c.rgb + (1.0 - c.a) * vec3(checker), 1.0);
}
)";

}  // namespace

DisplayPass::DisplayPass() {
  program_ = linkGlProgram(kVertex, kFragment, "viewer's display");
  glCreateVertexArrays(1, &vao_);
  // Our own sampler object: linear filtering for the scaled-up reduced-resolution
  // passes, without touching the renderer's texture parameters.
  glCreateSamplers(1, &sampler_);
  glSamplerParameteri(sampler_, GL_TEXTURE_MIN_FILTER, GL_LINEAR);
  glSamplerParameteri(sampler_, GL_TEXTURE_MAG_FILTER, GL_LINEAR);
  glSamplerParameteri(sampler_, GL_TEXTURE_WRAP_S, GL_CLAMP_TO_EDGE);
  glSamplerParameteri(sampler_, GL_TEXTURE_WRAP_T, GL_CLAMP_TO_EDGE);
}

DisplayPass::~DisplayPass() {
  glDeleteTextures(1, &preview_);
  glDeleteSamplers(1, &sampler_);
  glDeleteVertexArrays(1, &vao_);
  glDeleteProgram(program_);
}

void DisplayPass::draw(const DisplaySource& src, int width, int height) {
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  glViewport(0, 0, width, height);
  glDisable(GL_BLEND);
  glDisable(GL_DEPTH_TEST);
  glDisable(GL_SCISSOR_TEST);
  glUseProgram(program_);
  glUniform2f(glGetUniformLocation(program_, "u_viewport"), float(width), float(height));
  glUniform1i(glGetUniformLocation(program_, "u_frames"), src.frames);
  glUniform4i(glGetUniformLocation(program_, "u_tiles"), src.tile_size, src.tiles_x, src.tiles_y, src.tiles_done);
  glUniform1i(glGetUniformLocation(program_, "u_hasPreview"), src.preview != 0);
  glBindTextureUnit(0, src.sum);
  glBindTextureUnit(1, src.preview);
  glBindSampler(0, sampler_);
  glBindSampler(1, sampler_);
  glBindVertexArray(vao_);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glBindSampler(0, 0);  // ImGui's font texture on unit 0 keeps its own filtering
  glBindSampler(1, 0);
  glBindTextureUnit(1, 0);
  glBindVertexArray(0);
  glUseProgram(0);
}

void DisplayPass::keepPreview(unsigned texture, int width, int height) {
  if (width != preview_width_ || height != preview_height_ || !preview_) {
    glDeleteTextures(1, &preview_);
    glCreateTextures(GL_TEXTURE_2D, 1, &preview_);
    glTextureStorage2D(preview_, 1, GL_RGBA32F, width, height);
    preview_width_ = width;
    preview_height_ = height;
  }
  glCopyImageSubData(texture, GL_TEXTURE_2D, 0, 0, 0, 0, preview_, GL_TEXTURE_2D, 0, 0, 0, 0, width, height, 1);
}

Image readAccumulation(unsigned texture, int width, int height, int frames) {
  std::vector<glm::vec4> rows(std::size_t(width) * std::size_t(height));
  glGetTextureImage(texture, 0, GL_RGBA, GL_FLOAT, GLsizei(rows.size() * sizeof(glm::vec4)), rows.data());
  GLenum error = glGetError();
  if (error != GL_NO_ERROR) throw Error("OpenGL: reading the rendered image failed (GL error " + std::to_string(error) + ")");
  Image image(width, height);
  const float n = float(frames > 0 ? frames : 1);
  for (int y = 0; y < height; ++y)
    for (int x = 0; x < width; ++x) image.at(x, y) = rows[std::size_t(height - 1 - y) * width + x] / n;
  return image;
}

}  // namespace voxray::viewer
