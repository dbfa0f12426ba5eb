#pragma once
// The ImGui panels (one per part of the scene), the on-screen overlays (frame time,
// clip-plane outlines, help) and the keyboard shortcuts.
#include <string>
#include <vector>

#include "core/scene.h"
#include "viewer/session.h"
#include "viewer/tf_editor.h"

namespace voxray::viewer {

// What the progressive renderer reports for the overlay.
struct ViewStats {
  double frame_ms = 0.0;  // GPU time of the last frame rendered
  int frames = 0;         // frames accumulated in the image on screen
  int target = 0;         // frames the refinement stops at
  int width = 0, height = 0;  // resolution of the image on screen
  int scale = 1;          // 1: full resolution; 2, 4, 8, 16: reduced while interacting
  double progress = 0.0;  // share of the frame in progress already rendered (tiled)
  double display_ms = 0.0;  // time between displayed frames (moving average): the UI's frame rate
};

struct UiState {
  bool show_panels = true, show_help = false, show_clip_outlines = true;
  std::string open_path, scene_path = "voxray-scene.json", screenshot_path = "voxray-screenshot.png";
  TfEditorState tf;
  int interactive_scale = 0;  // 0: adapt to the frame time; else 1, 2, 4 or 8
  bool coarse_step = true;    // twice the step while interacting
  int renderer = 0, renderer_in_use = 0;  // RendererChoice: chosen in the panel, and running
  std::string renderer_description;       // what renders, e.g. "CPU: 2 threads, AVX3"
  std::string error, message; // last failure (red) and last success line
  bool error_popup = false;   // open the error popup on the next frame
  // Requests from panels and shortcuts; the main loop carries them out and clears them.
  std::string request_open;
  bool request_save_scene = false, request_screenshot = false, request_reset_view = false, request_quit = false;

  void fail(const std::string& what, bool popup);
};

// Draws every panel; edits `edit` (a copy of the session's scene) in place.
void drawPanels(Scene& edit, const Session& session, const RecentFiles& recent, UiState& ui, const ViewStats& stats);
// Overlays drawn whether or not the panels are shown.
void drawOverlays(const Session& session, UiState& ui, const ViewStats& stats);
// A key press as GLFW reports it (key code, modifier bits).
struct KeyPress {
  int key, mods;
};
// Keyboard shortcuts from the presses queued since the last frame (ignored while a text
// field has the keyboard).
void handleShortcuts(UiState& ui, const std::vector<KeyPress>& presses);

}  // namespace voxray::viewer
