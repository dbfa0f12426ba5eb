#pragma once
// Small ImGui helpers for the scene's double-precision values. Every drag clamps what is
// typed into it (ImGuiSliderFlags_AlwaysClamp), so a field can never hold a value outside
// the range the scene accepts; the viewer still validates each edit before applying it.
#include <optional>
#include <string>

#include <glm/glm.hpp>
#include <imgui.h>
#include <imgui_stdlib.h>

namespace voxray::ui {

inline bool dragDouble(const char* label, double& v, float speed, double lo, double hi, const char* fmt = "%.3f",
                       ImGuiSliderFlags flags = 0) {
  return ImGui::DragScalar(label, ImGuiDataType_Double, &v, speed, &lo, &hi, fmt, flags | ImGuiSliderFlags_AlwaysClamp);
}

inline bool sliderDouble(const char* label, double& v, double lo, double hi, const char* fmt = "%.3f",
                         ImGuiSliderFlags flags = 0) {
  return ImGui::SliderScalar(label, ImGuiDataType_Double, &v, &lo, &hi, fmt, flags | ImGuiSliderFlags_AlwaysClamp);
}

template <int N>
bool dragVec(const char* label, glm::vec<N, double>& v, float speed, double lo = -1e9, double hi = 1e9,
             const char* fmt = "%.3f") {
  return ImGui::DragScalarN(label, ImGuiDataType_Double, &v[0], N, speed, &lo, &hi, fmt, ImGuiSliderFlags_AlwaysClamp);
}

inline bool colorEdit3(const char* label, glm::dvec3& c) {
  float f[3] = {float(c.r), float(c.g), float(c.b)};
  if (!ImGui::ColorEdit3(label, f, ImGuiColorEditFlags_Float)) return false;
  c = glm::clamp(glm::dvec3(f[0], f[1], f[2]), 0.0, 1.0);
  return true;
}

inline bool colorEdit4(const char* label, glm::dvec4& c, ImGuiColorEditFlags flags = 0) {
  float f[4] = {float(c.r), float(c.g), float(c.b), float(c.a)};
  if (!ImGui::ColorEdit4(label, f, ImGuiColorEditFlags_Float | ImGuiColorEditFlags_AlphaBar | flags)) return false;
  c = glm::clamp(glm::dvec4(f[0], f[1], f[2], f[3]), 0.0, 1.0);
  return true;
}

// An optional scene value: a checkbox "auto" (std::nullopt: the volume-dependent default)
// and, when unchecked, a slider that starts from `resolved` (the default it replaces).
inline bool optionalSlider(const char* label, std::optional<double>& v, double resolved, double lo, double hi,
                           const char* fmt = "%.3f") {
  ImGui::PushID(label);
  bool automatic = !v.has_value();
  bool changed = ImGui::Checkbox("auto", &automatic);
  if (changed) v = automatic ? std::nullopt : std::optional<double>(resolved);
  ImGui::SameLine();
  double value = v.value_or(resolved);
  ImGui::BeginDisabled(automatic);
  if (sliderDouble(label, value, lo, hi, fmt) && v) {
    *v = value;
    changed = true;
  }
  ImGui::EndDisabled();
  ImGui::PopID();
  return changed;
}

// A path field with a button after it (disabled unless `enabled`); true when pressed.
inline bool pathAndButton(const char* id, std::string& path, const char* button, bool enabled, float width = 230.0f) {
  ImGui::SetNextItemWidth(width);
  ImGui::InputText(id, &path);
  ImGui::SameLine();
  ImGui::BeginDisabled(!enabled);
  bool pressed = ImGui::Button(button);
  ImGui::EndDisabled();
  return pressed;
}

}  // namespace voxray::ui
