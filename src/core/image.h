#pragma once
// A rendered picture: linear RGBA floats, row 0 at the top, colour premultiplied
// by alpha as the compositing leaves it (DESIGN.md §5).
#include <cstdint>
#include <vector>

#include <glm/glm.hpp>

namespace voxray {

struct Image {
  int width = 0, height = 0;
  std::vector<glm::vec4> pixels;

  Image() = default;
  Image(int w, int h) : width(w), height(h), pixels(std::size_t(w) * std::size_t(h), glm::vec4(0.0f)) {}
  glm::vec4& at(int x, int y) { return pixels[std::size_t(y) * width + x]; }
  const glm::vec4& at(int x, int y) const { return pixels[std::size_t(y) * width + x]; }
};

// 8-bit RGBA with straight alpha, as a PNG stores it: colour divided by alpha.
std::vector<std::uint8_t> toRgba8(const Image& image);
// The same with 16 bits per channel (0..65535), as a 16-bit PNG stores it.
std::vector<std::uint16_t> toRgba16(const Image& image);

// Peak signal-to-noise ratio in dB of two 8-bit RGBA buffers over the RGB channels
// (infinity when they are equal).
double psnr(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b);

}  // namespace voxray
