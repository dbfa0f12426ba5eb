#include "viewer/tf_editor.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

#include <imgui.h>
#include <imgui_stdlib.h>

#include "core/error.h"
#include "io/scene_file.h"
#include "io/tf_formats.h"
#include "viewer/widgets.h"

namespace voxray::viewer {

namespace {

constexpr float kCurveHeight = 110.0f;
constexpr float kStripHeight = 18.0f;
constexpr float kStripGap = 4.0f;
constexpr float kPickRadius = 7.0f;

const char* kTypeNames[] = {"points", "lut", "bands", "preset", "file"};  // TfType order

ImU32 rgba(glm::vec4 c) { return ImGui::ColorConvertFloat4ToU32(ImVec4(c.r, c.g, c.b, c.a)); }

// Maps between data values / alphas and screen positions of the canvas.
struct Axes {
  ImVec2 origin;
  float width;
  double lo, hi;
  float xOf(double value) const { return origin.x + float((value - lo) / (hi - lo)) * width; }
  double valueOf(float x) const { return lo + double((x - origin.x) / width) * (hi - lo); }
  float yOf(double alpha) const { return origin.y + float(1.0 - alpha) * kCurveHeight; }
  double alphaOf(float y) const { return std::clamp(1.0 - double((y - origin.y) / kCurveHeight), 0.0, 1.0); }
  float stripTop() const { return origin.y + kCurveHeight + kStripGap; }
};

// The points the table was baked from when the lists are empty (bakeTransferFunction's
// defaults), so the user can grab the default ramp's ends like any other point.
void materializeDefaults(TransferFunctionDesc& tf, double lo, double hi) {
  if (tf.color_points.empty()) tf.color_points = {{lo, 0, 0, 0}, {hi, 1, 1, 1}};
  if (tf.opacity_points.empty()) tf.opacity_points = {{lo, 0}, {hi, 1}};
}

template <typename V>
int nearest(const std::vector<V>& points, const Axes& ax, ImVec2 mouse, bool use_alpha) {
  int best = -1;
  float best_d = kPickRadius;
  for (std::size_t i = 0; i < points.size(); ++i) {
    float dx = ax.xOf(points[i][0]) - mouse.x;
    float dy = use_alpha ? ax.yOf(points[i][1]) - mouse.y : 0.0f;
    float d = std::sqrt(dx * dx + dy * dy);
    if (d <= best_d) {
      best_d = d;
      best = int(i);
    }
  }
  return best;
}

void drawCanvas(TransferFunctionDesc& tf, const Session& session, TfEditorState& st, double lo, double hi) {
  const Histogram& hist = session.histogram();
  const TransferTable& table = session.table();
  // Under a window the points are drawn where the window moves them, not where they are.
  const bool editable = tf.type == TfType::points && !tf.window;
  ImDrawList* dl = ImGui::GetWindowDrawList();
  Axes ax{ImGui::GetCursorScreenPos(), std::max(ImGui::GetContentRegionAvail().x, 100.0f), lo, hi};
  const float total = kCurveHeight + kStripGap + kStripHeight + 8.0f;
  ImGui::InvisibleButton("tf_canvas", ImVec2(ax.width, total),
                         ImGuiButtonFlags_MouseButtonLeft | ImGuiButtonFlags_MouseButtonRight);
  const bool hovered = ImGui::IsItemHovered();
  const ImVec2 mouse = ImGui::GetIO().MousePos;
  const ImVec2 end(ax.origin.x + ax.width, ax.origin.y + kCurveHeight);

  // Histogram: log scale by default, since air or background usually dwarfs the tissue.
  dl->AddRectFilled(ax.origin, end, IM_COL32(25, 25, 30, 255));
  const double top = st.log_histogram ? std::log1p(hist.max_count) : hist.max_count;
  for (int b = 0; b < Histogram::kBins && top > 0; ++b) {
    double c = hist.counts[std::size_t(b)];
    double h = (st.log_histogram ? std::log1p(c) : c) / top;
    float x0 = ax.xOf(hist.range[0] + (hist.range[1] - hist.range[0]) * b / Histogram::kBins);
    float x1 = ax.xOf(hist.range[0] + (hist.range[1] - hist.range[0]) * (b + 1) / Histogram::kBins);
    dl->AddRectFilled(ImVec2(x0, end.y - float(h) * kCurveHeight), ImVec2(std::max(x1, x0 + 1.0f), end.y),
                      IM_COL32(90, 90, 100, 255));
  }
  if (tf.range || tf.window) {  // the span the table covers (range or window), when it is not the data range
    const glm::dvec2 span = transferRange(tf, glm::dvec2(lo, hi));
    for (double v : {span[0], span[1]})
      dl->AddLine(ImVec2(ax.xOf(v), ax.origin.y), ImVec2(ax.xOf(v), end.y), IM_COL32(120, 160, 255, 160));
  }

  // The baked table itself: the alpha curve and the colour strip (for every TF kind).
  const int samples = int(std::max(64.0f, ax.width / 2.0f));
  std::vector<ImVec2> curve;
  const float strip_y = ax.stripTop();
  for (int i = 0; i <= samples; ++i) {
    double v = lo + (hi - lo) * i / samples;
    glm::vec4 c = table.lookup(float(v));
    curve.emplace_back(ax.xOf(v), ax.yOf(c.a));
    if (i < samples) {
      float x1 = ax.xOf(lo + (hi - lo) * (i + 1) / samples);
      dl->AddRectFilled(ImVec2(ax.xOf(v), strip_y), ImVec2(x1 + 0.5f, strip_y + kStripHeight),
                        rgba(glm::vec4(glm::vec3(c), 1.0f)));
    }
  }
  dl->AddPolyline(curve.data(), int(curve.size()), editable ? IM_COL32(255, 255, 255, 140) : IM_COL32(255, 210, 80, 255),
                  0, 1.5f);

  if (!editable) {
    if (hovered) ImGui::SetTooltip("value %.4g", ax.valueOf(mouse.x));
    return;
  }

  // Handles: the opacity points on the curve, the colour points under the strip.
  std::vector<glm::dvec2> shown_alpha = tf.opacity_points;
  std::vector<glm::dvec4> shown_color = tf.color_points;
  if (shown_alpha.empty() || shown_color.empty()) {
    TransferFunctionDesc d;
    materializeDefaults(d, lo, hi);
    if (shown_alpha.empty()) shown_alpha = d.opacity_points;
    if (shown_color.empty()) shown_color = d.color_points;
  }
  std::vector<glm::dvec2> sorted = shown_alpha;
  std::sort(sorted.begin(), sorted.end(), [](auto& a, auto& b) { return a[0] < b[0]; });
  std::vector<ImVec2> line;
  for (const auto& p : sorted) line.emplace_back(ax.xOf(p[0]), ax.yOf(p[1]));
  dl->AddPolyline(line.data(), int(line.size()), IM_COL32(255, 210, 80, 255), 0, 2.0f);
  for (std::size_t i = 0; i < shown_alpha.size(); ++i) {
    bool active = st.drag == TfEditorState::Drag::opacity && st.drag_index == int(i);
    dl->AddCircleFilled(ImVec2(ax.xOf(shown_alpha[i][0]), ax.yOf(shown_alpha[i][1])), active ? 6.0f : 4.5f,
                        IM_COL32(255, 210, 80, 255));
  }
  for (std::size_t i = 0; i < shown_color.size(); ++i) {
    float x = ax.xOf(shown_color[i][0]);
    float y = strip_y + kStripHeight + 1.0f;
    ImU32 fill = rgba(glm::vec4(glm::vec3(shown_color[i][1], shown_color[i][2], shown_color[i][3]), 1.0f));
    bool selected = st.selected_color == int(i);
    dl->AddTriangleFilled(ImVec2(x, y - 6.0f), ImVec2(x - 6.0f, y + 7.0f), ImVec2(x + 6.0f, y + 7.0f), fill);
    dl->AddTriangle(ImVec2(x, y - 6.0f), ImVec2(x - 6.0f, y + 7.0f), ImVec2(x + 6.0f, y + 7.0f),
                    selected ? IM_COL32(255, 210, 80, 255) : IM_COL32(200, 200, 200, 255), selected ? 2.0f : 1.0f);
  }

  // Interaction. The first edit writes the shown defaults into the scene.
  const bool in_strip = mouse.y >= strip_y - 2.0f;
  auto pickAlpha = [&] { return in_strip ? -1 : nearest(shown_alpha, ax, mouse, true); };
  auto pickColor = [&] { return in_strip ? nearest(shown_color, ax, mouse, false) : -1; };
  if (hovered && ImGui::IsMouseDoubleClicked(ImGuiMouseButton_Left)) {
    if (in_strip ? pickColor() < 0 : pickAlpha() < 0) {
      materializeDefaults(tf, lo, hi);
      double v = std::clamp(ax.valueOf(mouse.x), lo, hi);
      if (in_strip) {
        glm::vec4 c = table.lookup(float(v));
        tf.color_points.push_back({v, c.r, c.g, c.b});
        st.selected_color = int(tf.color_points.size()) - 1;
      } else {
        tf.opacity_points.push_back({v, ax.alphaOf(mouse.y)});
      }
    }
  } else if (hovered && ImGui::IsMouseClicked(ImGuiMouseButton_Left)) {
    if (int a = pickAlpha(); a >= 0) {
      st.drag = TfEditorState::Drag::opacity;
      st.drag_index = a;
    } else if (int c = pickColor(); c >= 0) {
      st.drag = TfEditorState::Drag::color;
      st.drag_index = c;
      st.selected_color = c;
    }
  } else if (hovered && ImGui::IsMouseClicked(ImGuiMouseButton_Right)) {
    // Keep at least one point of each kind: an empty list would mean "default ramp".
    if (int a = pickAlpha(); a >= 0 && shown_alpha.size() > 1) {
      materializeDefaults(tf, lo, hi);
      tf.opacity_points.erase(tf.opacity_points.begin() + a);
    } else if (int c = pickColor(); c >= 0 && shown_color.size() > 1) {
      materializeDefaults(tf, lo, hi);
      tf.color_points.erase(tf.color_points.begin() + c);
      st.selected_color = -1;
    }
  }
  if (st.drag != TfEditorState::Drag::none) {
    if (!ImGui::IsMouseDown(ImGuiMouseButton_Left)) {
      st.drag = TfEditorState::Drag::none;
    } else {
      materializeDefaults(tf, lo, hi);
      double v = std::clamp(ax.valueOf(mouse.x), lo, hi);
      if (st.drag == TfEditorState::Drag::opacity && st.drag_index < int(tf.opacity_points.size()))
        tf.opacity_points[std::size_t(st.drag_index)] = {v, ax.alphaOf(mouse.y)};
      else if (st.drag == TfEditorState::Drag::color && st.drag_index < int(tf.color_points.size()))
        tf.color_points[std::size_t(st.drag_index)][0] = v;
    }
  }
  if (hovered) {
    glm::vec4 c = table.lookup(float(ax.valueOf(mouse.x)));
    ImGui::SetTooltip("value %.4g  alpha %.3f", ax.valueOf(mouse.x), c.a);
  }
  if (st.selected_color >= int(shown_color.size())) st.selected_color = -1;
}

void drawPointsControls(TransferFunctionDesc& tf, TfEditorState& st, double lo, double hi) {
  if (st.selected_color >= 0 && st.selected_color < int(tf.color_points.size())) {
    glm::dvec4& p = tf.color_points[std::size_t(st.selected_color)];
    glm::dvec3 c(p[1], p[2], p[3]);
    ImGui::SetNextItemWidth(220);
    if (ui::colorEdit3("colour of the selected point", c)) p = {p[0], c.r, c.g, c.b};
  } else {
    ImGui::TextDisabled("Click a colour marker under the strip to pick its colour.");
  }
  if (ImGui::TreeNode("Point values")) {
    const float speed = float((hi - lo) * 0.002);
    for (std::size_t i = 0; i < tf.opacity_points.size(); ++i) {
      ImGui::PushID(int(i));
      ImGui::SetNextItemWidth(260);
      ui::dragVec<2>("opacity (value, alpha)", tf.opacity_points[i], speed, -1e12, 1e12, "%.4g");
      tf.opacity_points[i][1] = std::clamp(tf.opacity_points[i][1], 0.0, 1.0);
      ImGui::PopID();
    }
    for (std::size_t i = 0; i < tf.color_points.size(); ++i) {
      ImGui::PushID(int(1000 + i));
      ImGui::SetNextItemWidth(120);
      ui::dragDouble("##value", tf.color_points[i][0], speed, -1e12, 1e12, "%.4g");
      ImGui::SameLine();
      glm::dvec3 c(tf.color_points[i][1], tf.color_points[i][2], tf.color_points[i][3]);
      if (ui::colorEdit3("colour", c)) tf.color_points[i] = {tf.color_points[i][0], c.r, c.g, c.b};
      ImGui::PopID();
    }
    ImGui::TreePop();
  }
}

void drawBandsControls(TransferFunctionDesc& tf, double lo, double hi) {
  Band& b = tf.bands;
  for (std::size_t i = 0; i < b.colors.size(); ++i) {
    ImGui::PushID(int(i));
    ui::colorEdit4("##colour", b.colors[i], ImGuiColorEditFlags_NoInputs);
    ImGui::SameLine();
    if (i < b.thresholds.size()) {
      // Each threshold stays between its neighbours, so the list keeps increasing.
      double min = i > 0 ? b.thresholds[i - 1] : lo;
      double max = i + 1 < b.thresholds.size() ? b.thresholds[i + 1] : hi;
      ImGui::SetNextItemWidth(260);
      ui::sliderDouble("threshold", b.thresholds[i], min, max, "%.4g");
    } else {
      ImGui::TextUnformatted("top band");
    }
    ImGui::PopID();
  }
  if (ImGui::Button("Add band")) {
    double last = b.thresholds.empty() ? lo : b.thresholds.back();
    b.thresholds.push_back(0.5 * (last + hi));
    b.colors.push_back(b.colors.empty() ? glm::dvec4(1.0, 1.0, 1.0, 0.5) : b.colors.back());
    if (b.colors.size() < b.thresholds.size() + 1) b.colors.insert(b.colors.begin(), glm::dvec4(0.0));
  }
  ImGui::SameLine();
  ImGui::BeginDisabled(b.thresholds.empty());
  if (ImGui::Button("Remove top band")) {
    b.thresholds.pop_back();
    b.colors.pop_back();
  }
  ImGui::EndDisabled();
}

}  // namespace

void drawTransferFunctionEditor(TransferFunctionDesc& tf, const Session& session, TfEditorState& st) {
  glm::dvec2 range = session.volume().range;
  if (!(range[1] > range[0])) range[1] = range[0] + 1.0;
  const double lo = range[0], hi = range[1];

  int type = int(tf.type);
  ImGui::SetNextItemWidth(110);
  if (ImGui::Combo("type", &type, kTypeNames, IM_ARRAYSIZE(kTypeNames)) && type != int(tf.type)) {
    tf.type = TfType(type);
    // Give the new kind what sceneFromJson requires of it.
    if (tf.type == TfType::bands && tf.bands.colors.empty())
      tf.bands = {{0.5 * (lo + hi)}, {glm::dvec4(0.0), glm::dvec4(1.0, 1.0, 1.0, 0.5)}};
    if (tf.type == TfType::lut && tf.lut.empty()) tf.lut = st.lut_path;
    if (tf.type == TfType::file && tf.file.empty()) tf.file = st.file_path;
    if (tf.type == TfType::preset && tf.preset.empty()) {
      auto names = presetNames();
      if (!names.empty()) tf.preset = names.front();
    }
  }
  ImGui::SameLine();
  ImGui::SetNextItemWidth(150);
  if (ImGui::BeginCombo("preset", tf.type == TfType::preset ? tf.preset.c_str() : "(choose)")) {
    // Read only while the list is open; a preset file that does not read shows its error.
    std::vector<std::string> skipped;
    std::vector<PresetInfo> presets = listPresets(&skipped);
    for (const std::string& line : skipped) ImGui::TextColored(ImVec4(1.0f, 0.4f, 0.35f, 1.0f), "%s", line.c_str());
    for (const auto& p : presets) {
      if (ImGui::Selectable(p.name.c_str(), tf.type == TfType::preset && tf.preset == p.name)) {
        tf.type = TfType::preset;
        tf.preset = p.name;
      }
      if (ImGui::IsItemHovered() && !p.description.empty()) {
        ImGui::BeginTooltip();
        ImGui::PushTextWrapPos(420.0f);
        ImGui::TextUnformatted(p.description.c_str());
        ImGui::PopTextWrapPos();
        ImGui::EndTooltip();
      }
    }
    ImGui::EndCombo();
  }
  ImGui::SameLine();
  ImGui::Checkbox("log histogram", &st.log_histogram);

  drawCanvas(tf, session, st, lo, hi);

  switch (tf.type) {
    case TfType::points:
      if (tf.window)
        ImGui::TextDisabled("The window stretches the points; turn window/level off to drag them.");
      else
        ImGui::TextDisabled("Drag points; double-click adds (curve: opacity, strip: colour); right-click removes.");
      drawPointsControls(tf, st, lo, hi);
      break;
    case TfType::lut: {
      if (st.lut_path.empty() && !tf.lut.empty()) st.lut_path = tf.lut.string();
      ImGui::SetNextItemWidth(320);
      bool enter = ImGui::InputText("LUT image (PNG)", &st.lut_path, ImGuiInputTextFlags_EnterReturnsTrue);
      ImGui::SameLine();
      if ((ImGui::Button("Load LUT") || enter) && !st.lut_path.empty()) tf.lut = st.lut_path;
      break;
    }
    case TfType::bands:
      drawBandsControls(tf, lo, hi);
      break;
    case TfType::preset:
    case TfType::file:
      if (tf.type == TfType::preset) {
        ImGui::Text("Preset '%s' (read-only).", tf.preset.c_str());
      } else {
        if (st.file_path.empty() && !tf.file.empty()) st.file_path = tf.file.string();
        if (ui::pathAndButton("##tf_file", st.file_path, "Load TF file", !st.file_path.empty(), 320.0f)) tf.file = st.file_path;
        ImGui::SetNextItemWidth(200);
        ImGui::InputTextWithHint("name", "which TF, when the file holds several", &tf.name);
        ImGui::TextDisabled("ParaView .json, Slicer presets.xml / .vp.json, ImageVis3D .1dt, voxray preset");
      }
      ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.8f, 0.3f, 1.0f));
      for (const auto& w : session.tfWarnings()) ImGui::TextWrapped("warning: %s", w.c_str());
      ImGui::PopStyleColor();
      if (ImGui::Button("Edit a copy")) {
        // The preset's contents, with the scene's own range / unit distance if it set them.
        TransferFunctionDesc copy = session.resolvedTf();
        copy.preset.clear();
        copy.file.clear();
        copy.name.clear();
        copy.lut_pixels.clear();
        tf = copy;
      }
      break;
  }

  // tf.range and tf.unit_distance: the volume's range and smallest spacing unless set.
  bool custom_range = tf.range.has_value();
  if (ImGui::Checkbox("custom range", &custom_range)) tf.range = custom_range ? std::optional(range) : std::nullopt;
  if (tf.range) {
    ImGui::SameLine();
    ImGui::SetNextItemWidth(220);
    ui::dragVec<2>("##range", *tf.range, float((hi - lo) * 0.002), -1e12, 1e12, "%.4g");
  }
  ImGui::SameLine();
  ImGui::SetNextItemWidth(160);
  ui::optionalSlider("unit distance", tf.unit_distance, session.volume().smallestSpacing(),
                     1e-3 * session.volume().smallestSpacing(), 100.0 * session.volume().smallestSpacing(), "%.4g");

  // tf.window / tf.level: both or neither; they start from the span the TF covers now.
  bool windowed = tf.window.has_value();
  if (ImGui::Checkbox("window/level", &windowed)) {
    glm::dvec2 span = transferRange(session.resolvedTf(), range);
    tf.window = windowed ? std::optional(span[1] - span[0]) : std::nullopt;
    tf.level = windowed ? std::optional(0.5 * (span[0] + span[1])) : std::nullopt;
  }
  if (tf.window && tf.level) {
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    ui::dragDouble("window", *tf.window, float((hi - lo) * 0.002), 1e-6 * (hi - lo), 4.0 * (hi - lo), "%.4g");
    ImGui::SameLine();
    ImGui::SetNextItemWidth(150);
    ui::dragDouble("level", *tf.level, float((hi - lo) * 0.002), lo - (hi - lo), hi + (hi - lo), "%.4g");
  }

  // Save TF: what is shown (the resolved TF, window/level carried out).
  if (ui::pathAndButton("##tf_save", st.save_path, "Save TF", !st.save_path.empty(), 320.0f)) {
    try {
      writeTransferFunctionFile(session.resolvedTf(), range, st.save_path);
      st.save_status = "saved " + st.save_path;
    } catch (const Error& e) {
      st.save_status = e.what();
    }
  }
  ImGui::SameLine();
  ImGui::TextDisabled("%s", st.save_status.empty() ? ".json: ParaView, .1dt: ImageVis3D" : st.save_status.c_str());
}

}  // namespace voxray::viewer
