#include "core/image.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace voxray {

namespace {

// Straight-alpha RGBA quantised to 0..max: colour divided by alpha, both clamped to [0, 1].
template <typename T>
std::vector<T> toStraightRgba(const Image& image, float max) {
  std::vector<T> out(image.pixels.size() * 4);
  auto quantize = [max](float v) { return T(std::lround(std::clamp(v, 0.0f, 1.0f) * max)); };
  for (std::size_t i = 0; i < image.pixels.size(); ++i) {
    glm::vec4 p = image.pixels[i];
    float a = std::clamp(p.a, 0.0f, 1.0f);
    glm::vec3 straight = a > 0.0f ? glm::vec3(p) / a : glm::vec3(0.0f);
    out[4 * i + 0] = quantize(straight.r);
    out[4 * i + 1] = quantize(straight.g);
    out[4 * i + 2] = quantize(straight.b);
    out[4 * i + 3] = quantize(a);
  }
  return out;
}

}  // namespace

std::vector<std::uint8_t> toRgba8(const Image& image) { return toStraightRgba<std::uint8_t>(image, 255.0f); }
std::vector<std::uint16_t> toRgba16(const Image& image) { return toStraightRgba<std::uint16_t>(image, 65535.0f); }

double psnr(const std::vector<std::uint8_t>& a, const std::vector<std::uint8_t>& b) {
  VOXRAY_CHECK(a.size() == b.size() && a.size() % 4 == 0);
  double sum = 0.0;
  std::size_t n = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (i % 4 == 3) continue;
    double d = double(a[i]) - double(b[i]);
    sum += d * d;
    ++n;
  }
  if (sum == 0.0) return std::numeric_limits<double>::infinity();
  double mse = sum / double(n);
  return 10.0 * std::log10(255.0 * 255.0 / mse);
}

}  // namespace voxray
