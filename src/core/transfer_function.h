#pragma once
// The transfer function baked into one table, read by both renderers (the GL renderer
// uploads the same numbers as a 1D texture), so they classify a value identically.
#include <algorithm>
#include <cmath>
#include <vector>

#include <glm/glm.hpp>

#include "core/scene.h"

namespace voxray {

struct TransferTable {
  static constexpr int kSize = 4096;
  // Entry i holds the straight (not premultiplied) colour and the alpha of
  // value lo + i * (hi - lo) / (kSize - 1); values in between interpolate linearly,
  // values outside [lo, hi] take the end entries.
  std::vector<glm::vec4> rgba;
  float lo = 0.0f, hi = 1.0f;
  float scale = float(kSize - 1);  // (kSize - 1) / (hi - lo), set by the bakers

  // In the per-sample loop: forced inline, no division, no branch but the clamps and the
  // test for a value that is not finite (NaN, ±Inf: from a float volume's NaN or Inf
  // voxels), which is transparent and never becomes an index.
  [[gnu::always_inline]] glm::vec4 lookup(float value) const {
    if (!std::isfinite(value)) return glm::vec4(0.0f);
    float x = (value - lo) * scale;
    x = std::min(std::max(x, 0.0f), float(kSize - 1));
    int i = std::min(int(x), kSize - 2);
    float f = x - float(i);
    const glm::vec4* e = rgba.data() + i;
    return e[0] + (e[1] - e[0]) * f;
  }
};

// The value range the TF spans: the window [level - window/2, level + window/2] when
// tf.window/level are set, else tf.range, else the data range (widened when the data is
// constant, so that the table has a non-empty domain).
glm::dvec2 transferRange(const TransferFunctionDesc& tf, glm::dvec2 data_range);

// Fills empty point lists with the ramps bakeTransferFunction draws for them: grey
// and alpha 0 -> 1 over the data range (or the TF's range when the data is constant).
void fillDefaultPoints(TransferFunctionDesc& tf, glm::dvec2 data_range);

// The TF with its window/level carried out (and cleared): points are remapped linearly
// from their own span [min value, max value] onto the window; the LUT's span and the
// bands' thresholds move from tf.range (or the data range) onto it; tf.range becomes the
// window. With no window it returns `tf` unchanged (docs/RENDERING.md).
TransferFunctionDesc applyWindowLevel(const TransferFunctionDesc& tf, glm::dvec2 data_range);

// Bakes points, LUT or bands, after applyWindowLevel. A `preset` or `file` must have
// been replaced by its contents, and `lut_pixels` filled, by the io layer before this
// is called.
TransferTable bakeTransferFunction(const TransferFunctionDesc& tf, glm::dvec2 data_range);

// The same table with each alpha corrected for a step of `step` world units,
// alpha_step = 1 - (1 - alpha)^(step / unit_distance) (DESIGN.md §5).
TransferTable opacityCorrected(const TransferTable& table, double step, double unit_distance);

}  // namespace voxray
