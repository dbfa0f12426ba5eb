#include "viewer/panels.h"

#include <cstdio>

#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <imgui.h>
#include <imgui_stdlib.h>

#include "core/render_params.h"
#include "viewer/camera_control.h"
#include "viewer/widgets.h"

namespace voxray::viewer {

namespace {

const char* kModes[] = {"composite", "accumulate", "mip", "minip", "average", "isosurface"};
const char* kInterpolations[] = {"linear", "nearest"};
const char* kProjections[] = {"perspective", "orthographic"};
const char* kClipSpaces[] = {"texture", "world"};
const char* kScales[] = {"adaptive", "full", "1/2", "1/4", "1/8"};

constexpr float kPanelWidth = 390.0f;

template <typename E, std::size_t N>
bool enumCombo(const char* label, E& value, const char* (&names)[N]) {
  int i = int(value);
  if (!ImGui::Combo(label, &i, names, int(N))) return false;
  value = E(i);
  return true;
}

void volumeSection(const Session& session, const RecentFiles& recent, UiState& ui) {
  bool enter = ImGui::InputTextWithHint("##open", "volume file, folder or scene .json", &ui.open_path,
                                        ImGuiInputTextFlags_EnterReturnsTrue);
  ImGui::SameLine();
  if ((ImGui::Button("Open") || enter) && !ui.open_path.empty()) ui.request_open = ui.open_path;
  ImGui::TextDisabled("or drop a file onto the window");
  if (!recent.items().empty() && ImGui::TreeNode("Recent files")) {
    for (const auto& item : recent.items())
      if (ImGui::Selectable(item.c_str())) ui.request_open = item;
    ImGui::TreePop();
  }
  if (session.hasVolume()) {
    const Volume& v = session.volume();
    glm::dvec3 size = v.worldExtent();
    ImGui::Text("file     %s", v.source.c_str());
    ImGui::Text("dims     %lld x %lld x %lld", (long long)v.dims[0], (long long)v.dims[1], (long long)v.dims[2]);
    ImGui::Text("type     %s", scalarTypeName(v.type));
    ImGui::Text("spacing  %.4g x %.4g x %.4g mm", v.spacing.x, v.spacing.y, v.spacing.z);
    ImGui::Text("size     %.4g x %.4g x %.4g mm", size.x, size.y, size.z);
    ImGui::Text("range    [%.6g, %.6g]", v.range[0], v.range[1]);
  }
  ImGui::Separator();
  if (ui::pathAndButton("##scene_path", ui.scene_path, "Save scene", session.hasVolume())) ui.request_save_scene = true;
  if (ui::pathAndButton("##screenshot_path", ui.screenshot_path, "Save screenshot", session.hasVolume()))
    ui.request_screenshot = true;
}

void renderingSection(Scene& s, const Session& session, UiState& ui) {
  const Volume& v = session.volume();
  enumCombo("mode", s.render.mode, kModes);
  ui::dragDouble("step (voxels)", s.render.step, 0.005f, 0.01, 100.0, "%.3f");
  if (s.render.mode == RenderMode::isosurface)
    ui::optionalSlider("iso value", s.render.iso_value, 0.5 * (v.range[0] + v.range[1]), v.range[0], v.range[1], "%.4g");
  ImGui::Checkbox("jitter", &s.render.jitter);
  ImGui::SameLine();
  ImGui::SetNextItemWidth(150);
  enumCombo("interpolation", s.render.interpolation, kInterpolations);
  ui::sliderDouble("early exit", s.render.early_exit, 0.0, 1.0);
  if (ImGui::InputInt("progressive frames", &s.render.frames)) s.render.frames = std::clamp(s.render.frames, 1, 4096);
  ui::colorEdit4("background", s.image.background);
  static const char* kRenderers[] = {"auto", "OpenGL", "CPU"};  // RendererChoice order
  ImGui::SetNextItemWidth(110);
  ImGui::Combo("renderer", &ui.renderer, kRenderers, 3);
  ImGui::SameLine();
  ImGui::TextDisabled("%s", ui.renderer_description.c_str());
  ImGui::TextDisabled("While moving:");
  ImGui::SetNextItemWidth(110);
  ImGui::Combo("resolution", &ui.interactive_scale, kScales, 5);
  ImGui::SameLine();
  ImGui::Checkbox("double step", &ui.coarse_step);
}

void shadingSection(Scene& s, const Session& session) {
  const Volume& v = session.volume();
  ImGui::Checkbox("shading", &s.shading.enabled);
  ui::optionalSlider("threshold", s.shading.threshold, v.range[0], v.range[0], v.range[1], "%.4g");
  ui::dragDouble("gradient h (voxels)", s.shading.gradient_h, 0.01f, 0.01, 16.0);
  ui::dragDouble("ambient", s.shading.ambient, 0.005f, 0.0, 10.0);
  ui::dragDouble("diffuse", s.shading.diffuse, 0.005f, 0.0, 10.0);
  ui::dragDouble("specular", s.shading.specular, 0.005f, 0.0, 10.0);
  ui::dragDouble("shininess", s.shading.shininess, 0.5f, 0.0, 10000.0, "%.1f", ImGuiSliderFlags_Logarithmic);
  ImGui::Separator();
  if (ImGui::Checkbox("headlight", &s.light.headlight) && !s.light.headlight && !s.light.position)
    s.light.position = resolveCamera(s, v).position;  // a fixed light needs a position: start at the eye
  if (!s.light.headlight) {
    glm::dvec3 pos = s.light.position.value_or(glm::dvec3(0.0));
    if (ui::dragVec<3>("light position", pos, float(glm::length(v.worldExtent()) * 0.005))) s.light.position = pos;
  }
  ui::colorEdit3("light colour", s.light.color);
  ui::dragDouble("intensity", s.light.intensity, 0.01f, 0.0, 1000.0);
}

void clippingSection(Scene& s, const Session& session, UiState& ui) {
  enumCombo("space", s.clip.space, kClipSpaces);
  ImGui::SameLine();
  ImGui::Checkbox("outlines", &ui.show_clip_outlines);
  ImGui::TextDisabled("kept where a*x + b*y + c*z + d < 0");
  const auto bounds = session.volume().worldBounds();
  const float speed = s.clip.space == ClipSpace::texture ? 0.002f : float(glm::length(bounds[1] - bounds[0]) * 0.002);
  int remove = -1;
  for (std::size_t i = 0; i < s.clip.planes.size(); ++i) {
    ImGui::PushID(int(i));
    ImGui::SetNextItemWidth(250);
    ui::dragVec<4>("##plane", s.clip.planes[i], speed, -1e9, 1e9, "%.3f");
    ImGui::SameLine();
    if (ImGui::SmallButton("flip")) s.clip.planes[i] = -s.clip.planes[i];
    ImGui::SameLine();
    if (ImGui::SmallButton("x")) remove = int(i);
    ImGui::PopID();
  }
  if (remove >= 0) s.clip.planes.erase(s.clip.planes.begin() + remove);
  ImGui::BeginDisabled(int(s.clip.planes.size()) >= kMaxClipPlanes);
  if (ImGui::Button("Add plane")) {
    // A plane through the middle of the box, keeping its -x half.
    glm::dvec3 c = 0.5 * (bounds[0] + bounds[1]);
    s.clip.planes.push_back(s.clip.space == ClipSpace::texture ? glm::dvec4(1, 0, 0, -0.5) : glm::dvec4(1, 0, 0, -c.x));
  }
  ImGui::EndDisabled();
}

void cameraSection(Scene& s, const Session& session, UiState& ui) {
  const Volume& v = session.volume();
  enumCombo("projection", s.camera.projection, kProjections);
  if (s.camera.projection == Projection::perspective)
    ui::sliderDouble("fov (deg)", s.camera.fov_deg, 0.1, 179.0, "%.1f");
  else
    ui::optionalSlider("height", s.camera.ortho_height, resolveCamera(s, v).ortho_height, 1e-3,
                       4.0 * glm::length(v.worldExtent()), "%.4g");
  ResolvedCamera cam = resolveCamera(s, v);
  const float speed = float(glm::length(v.worldExtent()) * 0.002);
  bool moved = ui::dragVec<3>("position", cam.position, speed, -1e9, 1e9, "%.2f");
  moved |= ui::dragVec<3>("target", cam.target, speed, -1e9, 1e9, "%.2f");
  moved |= ui::dragVec<3>("up", cam.up, 0.01f, -1.0, 1.0, "%.3f");
  if (moved) {
    s.camera.position = cam.position;
    s.camera.target = cam.target;
    s.camera.up = cam.up;
  }
  if (ImGui::Button("Reset view (R)")) ui.request_reset_view = true;
  ImGui::SameLine();
  if (ImGui::Button("Fit volume")) {
    s.camera.position.reset();
    s.camera.target.reset();
    s.camera.up.reset();
    s.camera.ortho_height.reset();
  }
}

void errorPopup(UiState& ui) {
  if (ui.error_popup) {
    ImGui::OpenPopup("Error");
    ui.error_popup = false;
  }
  if (ImGui::BeginPopupModal("Error", nullptr, ImGuiWindowFlags_AlwaysAutoResize)) {
    ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.45f, 0.4f, 1.0f));
    ImGui::PushTextWrapPos(560.0f);
    ImGui::TextUnformatted(ui.error.c_str());
    ImGui::PopTextWrapPos();
    ImGui::PopStyleColor();
    if (ImGui::Button("OK") || ImGui::IsKeyPressed(GLFW_KEY_ENTER) || ImGui::IsKeyPressed(GLFW_KEY_ESCAPE))
      ImGui::CloseCurrentPopup();
    ImGui::EndPopup();
  }
}

}  // namespace

void UiState::fail(const std::string& what, bool popup) {
  error = what;
  message.clear();
  error_popup = error_popup || popup;
  std::fprintf(stderr, "voxray: error: %s\n", what.c_str());
}

void drawPanels(Scene& edit, const Session& session, const RecentFiles& recent, UiState& ui, const ViewStats&) {
  errorPopup(ui);
  if (!ui.show_panels) return;
  const ImVec2 display = ImGui::GetIO().DisplaySize;
  ImGui::SetNextWindowPos(ImVec2(8, 8), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(kPanelWidth, std::max(200.0f, display.y - 16)), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowBgAlpha(0.85f);
  if (ImGui::Begin("voxray")) {
    ImGui::PushItemWidth(200);
    // The last failure and the last success, always in sight.
    if (!ui.error.empty()) {
      ImGui::PushStyleColor(ImGuiCol_Text, ImVec4(1.0f, 0.4f, 0.35f, 1.0f));
      ImGui::TextWrapped("%s", ui.error.c_str());
      ImGui::PopStyleColor();
    } else if (!ui.message.empty()) {
      ImGui::TextColored(ImVec4(0.5f, 0.9f, 0.5f, 1.0f), "%s", ui.message.c_str());
    }
    ImGui::SetNextItemOpen(true, ImGuiCond_Once);
    if (ImGui::CollapsingHeader("Volume")) volumeSection(session, recent, ui);
    if (session.hasVolume()) {
      ImGui::SetNextItemOpen(true, ImGuiCond_Once);
      if (ImGui::CollapsingHeader("Rendering")) renderingSection(edit, session, ui);
      ImGui::SetNextItemOpen(edit.shading.enabled, ImGuiCond_Once);
      if (ImGui::CollapsingHeader("Shading & light")) shadingSection(edit, session);
      ImGui::SetNextItemOpen(!edit.clip.planes.empty(), ImGuiCond_Once);
      if (ImGui::CollapsingHeader("Clipping")) clippingSection(edit, session, ui);
      if (ImGui::CollapsingHeader("Camera")) cameraSection(edit, session, ui);
    }
    ImGui::PopItemWidth();
  }
  ImGui::End();

  if (!session.hasVolume()) return;
  const float tf_height = 340.0f;
  ImGui::SetNextWindowPos(ImVec2(kPanelWidth + 16, display.y - tf_height - 8), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowSize(ImVec2(std::max(300.0f, display.x - kPanelWidth - 24), tf_height), ImGuiCond_FirstUseEver);
  ImGui::SetNextWindowBgAlpha(0.85f);
  if (ImGui::Begin("Transfer function")) drawTransferFunctionEditor(edit.tf, session, ui.tf);
  ImGui::End();
}

void drawOverlays(const Session& session, UiState& ui, const ViewStats& stats) {
  const ImGuiIO& io = ImGui::GetIO();
  const glm::dvec2 size(io.DisplaySize.x, io.DisplaySize.y);

  // Clip-plane outlines: where each plane cuts the volume box, through the render camera.
  if (session.hasVolume() && ui.show_clip_outlines) {
    ImDrawList* dl = ImGui::GetBackgroundDrawList();
    const Scene& s = session.scene();
    for (std::size_t i = 0; i < s.clip.planes.size(); ++i) {
      std::vector<ImVec2> poly;
      for (const auto& p : clipPlaneOutline(session.volume(), s.clip.planes[i], s.clip.space)) {
        auto q = projectToView(session.params(), p, size);
        if (!q) {
          poly.clear();
          break;
        }
        poly.emplace_back(float(q->x), float(q->y));
      }
      if (poly.size() < 3) continue;
      dl->AddPolyline(poly.data(), int(poly.size()), IM_COL32(255, 220, 60, 220), ImDrawFlags_Closed, 2.0f);
      ImVec2 c(0, 0);
      for (const auto& p : poly) c = ImVec2(c.x + p.x / float(poly.size()), c.y + p.y / float(poly.size()));
      char label[32];
      std::snprintf(label, sizeof label, "plane %zu", i + 1);
      dl->AddText(c, IM_COL32(255, 220, 60, 255), label);
    }
  }

  // Frame time and progress, top right.
  ImGui::SetNextWindowPos(ImVec2(io.DisplaySize.x - 8, 8), ImGuiCond_Always, ImVec2(1, 0));
  ImGui::SetNextWindowBgAlpha(0.6f);
  const ImGuiWindowFlags overlay = ImGuiWindowFlags_NoDecoration | ImGuiWindowFlags_AlwaysAutoResize |
                                   ImGuiWindowFlags_NoSavedSettings | ImGuiWindowFlags_NoFocusOnAppearing |
                                   ImGuiWindowFlags_NoNav | ImGuiWindowFlags_NoMove;
  if (ImGui::Begin("##stats", nullptr, overlay)) {
    if (session.hasVolume()) {
      if (stats.progress > 0.0)
        ImGui::Text("%.1f ms/frame   frame %d/%d (%d%%)", stats.frame_ms, stats.frames, stats.target,
                    int(stats.progress * 100.0));
      else
        ImGui::Text("%.1f ms/frame   frame %d/%d", stats.frame_ms, stats.frames, stats.target);
      if (stats.display_ms > 0.0)
        ImGui::Text("display %.0f fps (%.0f ms per displayed frame)", 1000.0 / stats.display_ms, stats.display_ms);
      if (stats.scale > 1)
        ImGui::Text("%d x %d (1/%d while moving)", stats.width, stats.height, stats.scale);
      else
        ImGui::Text("%d x %d", stats.width, stats.height);
    } else {
      ImGui::TextUnformatted("No volume: type a path in the Volume panel or drop a file here.");
    }
    ImGui::TextDisabled("H or F1: help");
  }
  ImGui::End();

  if (!ui.show_help) return;
  ImGui::SetNextWindowPos(ImVec2(io.DisplaySize.x * 0.5f, io.DisplaySize.y * 0.5f), ImGuiCond_Always, ImVec2(0.5f, 0.5f));
  ImGui::SetNextWindowBgAlpha(0.92f);
  if (ImGui::Begin("Help", &ui.show_help, ImGuiWindowFlags_AlwaysAutoResize | ImGuiWindowFlags_NoSavedSettings)) {
    static const char* kRows[][2] = {
        {"left drag", "orbit around the target"},
        {"right or middle drag", "pan"},
        {"mouse wheel", "zoom (perspective: distance, orthographic: height)"},
        {"R", "reset the view to the scene's camera"},
        {"H or F1", "show / hide this help"},
        {"Tab", "show / hide the panels"},
        {"Ctrl+S", "save the scene (path in the Volume panel)"},
        {"P or F12", "save a screenshot of the render (no panels)"},
        {"Ctrl+Q", "quit"},
        {"drop a file", "open a volume or scene"},
        {"TF editor", "drag points; double-click adds; right-click removes"},
    };
    if (ImGui::BeginTable("keys", 2, ImGuiTableFlags_RowBg)) {
      for (const auto& row : kRows) {
        ImGui::TableNextRow();
        ImGui::TableNextColumn();
        ImGui::TextColored(ImVec4(1.0f, 0.85f, 0.3f, 1.0f), "%s", row[0]);
        ImGui::TableNextColumn();
        ImGui::TextUnformatted(row[1]);
      }
      ImGui::EndTable();
    }
  }
  ImGui::End();
}

void handleShortcuts(UiState& ui, const std::vector<KeyPress>& presses) {
  if (ImGui::GetIO().WantTextInput) return;
  for (const KeyPress& press : presses) {
    const bool ctrl = (press.mods & GLFW_MOD_CONTROL) != 0;
    switch (press.key) {
      case GLFW_KEY_H:
      case GLFW_KEY_F1: ui.show_help = !ui.show_help; break;
      case GLFW_KEY_ESCAPE: ui.show_help = false; break;
      case GLFW_KEY_TAB: ui.show_panels = !ui.show_panels; break;
      case GLFW_KEY_R:
        if (!ctrl) ui.request_reset_view = true;
        break;
      case GLFW_KEY_P:
      case GLFW_KEY_F12: ui.request_screenshot = true; break;
      case GLFW_KEY_S:
        if (ctrl) ui.request_save_scene = true;
        break;
      case GLFW_KEY_Q:
        if (ctrl) ui.request_quit = true;
        break;
      default: break;
    }
  }
}

}  // namespace voxray::viewer
