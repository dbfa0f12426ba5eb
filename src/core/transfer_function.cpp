#include "core/transfer_function.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <string>

#include "core/error.h"

namespace voxray {

namespace {

// Piecewise-linear interpolation through (value, y) points sorted by value,
// constant beyond the first and last point.
template <typename Y>
Y piecewiseLinear(const std::vector<std::pair<double, Y>>& points, double value) {
  if (value <= points.front().first) return points.front().second;
  if (value >= points.back().first) return points.back().second;
  auto upper = std::upper_bound(points.begin(), points.end(), value,
                                [](double v, const std::pair<double, Y>& p) { return v < p.first; });
  auto lower = upper - 1;
  double span = upper->first - lower->first;
  double f = span > 0 ? (value - lower->first) / span : 1.0;
  return lower->second + (upper->second - lower->second) * f;
}

template <typename Y>
void sortByValue(std::vector<std::pair<double, Y>>& points) {
  std::stable_sort(points.begin(), points.end(), [](const auto& a, const auto& b) { return a.first < b.first; });
}

double entryValue(const TransferTable& t, int i) {
  return double(t.lo) + double(i) * (double(t.hi) - double(t.lo)) / double(TransferTable::kSize - 1);
}

}  // namespace

glm::dvec2 transferRange(const TransferFunctionDesc& tf, glm::dvec2 data_range) {
  if (tf.window && tf.level) return {*tf.level - 0.5 * *tf.window, *tf.level + 0.5 * *tf.window};
  glm::dvec2 r = tf.range.value_or(data_range);
  if (!(r[1] > r[0])) {
    // A constant volume (or an empty tf.range): widen by 0.5, or for a large value by 10^-4
    // of it, so that the bounds differ in float by ~1700 steps (1 / (hi - lo) finite, the
    // value's place in the table exact to ~0.1 %).
    const double half = std::max(0.5, std::abs(r[0]) * 1e-4);
    r = {r[0] - half, r[0] + half};
  }
  return r;
}

void fillDefaultPoints(TransferFunctionDesc& tf, glm::dvec2 data_range) {
  TransferFunctionDesc unwindowed = tf;
  unwindowed.window.reset();
  glm::dvec2 data = data_range[1] > data_range[0] ? data_range : transferRange(unwindowed, data_range);
  if (tf.color_points.empty()) tf.color_points = {{data[0], 0, 0, 0}, {data[1], 1, 1, 1}};
  if (tf.opacity_points.empty()) tf.opacity_points = {{data[0], 0}, {data[1], 1}};
}

TransferFunctionDesc applyWindowLevel(const TransferFunctionDesc& tf, glm::dvec2 data_range) {
  if (!tf.window || !tf.level) return tf;
  const glm::dvec2 window = transferRange(tf, data_range);
  TransferFunctionDesc out = tf;
  out.window.reset();
  out.level.reset();
  // The span the TF covers before the window moves it: tf.range or the data range...
  glm::dvec2 span = transferRange(out, data_range);
  if (out.type == TfType::points) {
    // ...or, for points, their own span (the default ramps as bakeTransferFunction draws them).
    fillDefaultPoints(out, data_range);
    span = {out.color_points[0][0], out.color_points[0][0]};
    for (const auto& p : out.color_points) span = {std::min(span[0], p[0]), std::max(span[1], p[0])};
    for (const auto& p : out.opacity_points) span = {std::min(span[0], p[0]), std::max(span[1], p[0])};
  }
  // v -> window lo + (v - span lo) / (span width) * window width; a lone value goes to the level.
  auto remap = [&](double v) {
    if (!(span[1] > span[0])) return 0.5 * (window[0] + window[1]);
    return window[0] + (v - span[0]) / (span[1] - span[0]) * (window[1] - window[0]);
  };
  for (auto& p : out.color_points) p[0] = remap(p[0]);
  for (auto& p : out.opacity_points) p[0] = remap(p[0]);
  for (double& t : out.bands.thresholds) t = remap(t);
  out.range = window;
  return out;
}

TransferTable bakeTransferFunction(const TransferFunctionDesc& windowed, glm::dvec2 data_range) {
  VOXRAY_CHECK(windowed.type != TfType::preset && windowed.type != TfType::file);
  const TransferFunctionDesc tf = applyWindowLevel(windowed, data_range);
  TransferTable table;
  glm::dvec2 range = transferRange(tf, data_range);
  table.lo = float(range[0]);
  table.hi = float(range[1]);
  table.scale = float(double(TransferTable::kSize - 1) / (range[1] - range[0]));
  // Both renderers hold the table's span in 32-bit floats; a span beyond them (a window of
  // 1e308, a float64 volume holding +-1e308) would make every lookup NaN.
  if (!(std::isfinite(table.lo) && std::isfinite(table.hi) && std::isfinite(table.scale) && table.scale > 0.0f)) {
    char text[160];
    std::snprintf(text, sizeof text, "[%g, %g]", range[0], range[1]);
    throw Error(std::string("transfer function range ") + text +
                (tf.range || windowed.window ? " (tf.range or tf.window/tf.level)" : " (the data range)") +
                " is beyond what the renderers hold (32-bit floats, |value| < 3.4e38); set a narrower tf.range "
                "or tf.window/tf.level");
  }
  table.rgba.resize(TransferTable::kSize);

  switch (tf.type) {
    case TfType::points: {
      TransferFunctionDesc filled = tf;
      fillDefaultPoints(filled, data_range);
      std::vector<std::pair<double, glm::dvec3>> colors;
      for (const auto& p : filled.color_points) colors.push_back({p[0], glm::dvec3(p[1], p[2], p[3])});
      std::vector<std::pair<double, double>> alphas;
      for (const auto& p : filled.opacity_points) alphas.push_back({p[0], p[1]});
      sortByValue(colors);
      sortByValue(alphas);
      for (int i = 0; i < TransferTable::kSize; ++i) {
        double v = entryValue(table, i);
        table.rgba[i] = glm::vec4(glm::vec3(piecewiseLinear(colors, v)), float(piecewiseLinear(alphas, v)));
      }
      break;
    }
    case TfType::lut: {
      if (tf.lut_pixels.empty()) throw fileError(tf.lut.string(), "the LUT image has no pixels");
      // The LUT's pixel centres span [lo, hi] like the table's entries.
      std::vector<std::pair<double, glm::dvec4>> points;
      std::size_t n = tf.lut_pixels.size();
      for (std::size_t k = 0; k < n; ++k) {
        double v = n == 1 ? range[0] : range[0] + (range[1] - range[0]) * double(k) / double(n - 1);
        points.push_back({v, tf.lut_pixels[k]});
      }
      for (int i = 0; i < TransferTable::kSize; ++i) table.rgba[i] = glm::vec4(piecewiseLinear(points, entryValue(table, i)));
      break;
    }
    case TfType::bands: {
      const Band& b = tf.bands;
      VOXRAY_CHECK(b.colors.size() == b.thresholds.size() + 1);
      for (int i = 0; i < TransferTable::kSize; ++i) {
        double v = entryValue(table, i);
        std::size_t band = std::upper_bound(b.thresholds.begin(), b.thresholds.end(), v) - b.thresholds.begin();
        table.rgba[i] = glm::vec4(b.colors[band]);
      }
      break;
    }
    case TfType::preset:
    case TfType::file:
      break;
  }
  return table;
}

TransferTable opacityCorrected(const TransferTable& table, double step, double unit_distance) {
  TransferTable out = table;
  double exponent = step / unit_distance;
  for (glm::vec4& e : out.rgba) e.a = float(1.0 - std::pow(1.0 - std::clamp(double(e.a), 0.0, 1.0), exponent));
  return out;
}

}  // namespace voxray
