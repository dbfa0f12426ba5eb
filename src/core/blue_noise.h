#pragma once
// A 64x64 tileable blue-noise pattern of ranks 0..4095 (values (rank + 0.5) / 4096),
// used for the per-pixel jitter of the first sample. Both renderers read this table.
#include <array>

namespace voxray {

inline constexpr int kBlueNoiseSize = 64;

// Values in [0, 1), row-major, y * 64 + x. Built once, deterministically.
const std::array<float, kBlueNoiseSize * kBlueNoiseSize>& blueNoise();

// Jitter of pixel (x, y) in progressive frame `frame`: the blue-noise value shifted by
// a golden-ratio sequence so that successive frames fill the gaps of the previous ones.
inline float jitterOffset(const std::array<float, kBlueNoiseSize * kBlueNoiseSize>& noise, int x, int y, int frame) {
  float v = noise[(y & (kBlueNoiseSize - 1)) * kBlueNoiseSize + (x & (kBlueNoiseSize - 1))];
  v += float(frame) * 0.61803398875f;
  return v - float(int(v));
}

}  // namespace voxray
