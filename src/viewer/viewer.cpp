// `voxray view`: the window, the main loop and the progressive refinement.
//
// Each displayed frame: read input, let the panels edit a copy of the scene, apply the copy
// if it validates (Session::applyEdit), then render what fits in a small time budget into
// the renderer's accumulation target (see Refiner) and show the mean of what has
// accumulated, with the ImGui panels on top.
#include "viewer/viewer.h"

#include <algorithm>
#include <chrono>
#include <cstdlib>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <epoxy/gl.h>  // before GLFW, which then declares no GL of its own
#define GLFW_INCLUDE_NONE
#include <GLFW/glfw3.h>
#include <backends/imgui_impl_glfw.h>
#include <backends/imgui_impl_opengl3.h>
#include <imgui.h>

#include "core/error.h"
#include "gl/gl_renderer.h"
#include "io/png_io.h"
#include "io/scene_file.h"
#include "viewer/camera_control.h"
#include "viewer/display.h"
#include "viewer/panels.h"
#include "viewer/render_backend.h"
#include "viewer/session.h"

namespace voxray {

namespace {

using namespace viewer;

// Frames a freshly opened scene refines to when it asks for only one but jitters:
// one jittered frame is noisy, 32 are smooth.
constexpr int kDefaultViewerFrames = 32;
// A change this recent counts as "still moving": render reduced.
constexpr double kSettleSeconds = 0.2;

std::string g_glfw_error;                 // GLFW reports failures through a callback
std::vector<std::string> g_dropped_files; // filled by the drop callback, read by the loop
// Key presses queued by the key callback. ImGui 1.86 polls key state once per frame, so
// a tap shorter than a frame (frames are slow on a software GL) would be lost.
std::vector<KeyPress> g_key_presses;

void onGlfwError(int, const char* description) { g_glfw_error = description ? description : "unknown error"; }
void onDrop(GLFWwindow*, int count, const char** paths) {
  for (int i = 0; i < count; ++i) g_dropped_files.emplace_back(paths[i]);
}
void onKey(GLFWwindow*, int key, int, int action, int mods) {
  if (action == GLFW_PRESS) g_key_presses.push_back({key, mods});
}

double now() {
  using namespace std::chrono;
  return duration<double>(steady_clock::now().time_since_epoch()).count();
}

// RAII for the C-style GLFW / ImGui set-up, so an exception leaves nothing behind.
struct GlfwLibrary {
  ~GlfwLibrary() { glfwTerminate(); }
};
struct Window {
  GLFWwindow* handle = nullptr;
  ~Window() {
    if (handle) glfwDestroyWindow(handle);
  }
};
struct ImGuiContextGuard {
  bool glfw = false, gl = false;
  ~ImGuiContextGuard() {
    if (gl) ImGui_ImplOpenGL3_Shutdown();
    if (glfw) ImGui_ImplGlfw_Shutdown();
    ImGui::DestroyContext();
  }
};

// Progressive rendering. A change first shows one reduced-resolution frame (the preview;
// repeated while the scene keeps changing). Once it holds still, the full-resolution
// image accumulates frame after frame. A full frame is drawn tile by tile (scissored
// addFrame calls) within a time budget per displayed frame, so even a software
// rasterizer that needs seconds per frame keeps the window responsive; the preview fills
// the tiles that the first frame has not reached yet.
class Refiner {
 public:
  void step(RenderBackend& r, DisplayPass& display, const Session& session, const UiState& ui, bool moving,
            bool scripted) {
    if (!session.hasVolume()) return;
    const Scene& s = session.scene();
    stats.target = s.render.jitter ? s.render.frames : 1;
    if (session.revision() != revision_) {
      revision_ = session.revision();
      if (!scripted) {
        renderPreview(r, session, ui);
        return;
      }
      startFull(r, session, false);
    } else if (mode_ == Mode::preview && !moving) {
      display.keepPreview(r.sumTexture(), stats.width, stats.height);
      startFull(r, session, true);
    }
    if (mode_ == Mode::full && passes_ < stats.target) renderTiles(r, session, scripted);
    stats.frames = passes_;
  }
  bool done(const Session& session) const {
    return session.hasVolume() && mode_ == Mode::full && revision_ == session.revision() && passes_ >= stats.target;
  }
  // Complete frames in the accumulation target (what a screenshot divides by).
  int frames() const { return passes_; }
  // Starts over from a preview on the next step (e.g. after the renderer changed).
  void restart() {
    revision_ = ~std::uint64_t(0);
    mode_ = Mode::none;
  }
  DisplaySource source(const RenderBackend& r, const DisplayPass& display) const {
    DisplaySource src;
    src.sum = r.sumTexture();
    if (mode_ == Mode::preview) {
      src.frames = 1;
      return src;
    }
    src.frames = passes_;
    src.tile_size = kTile;
    src.tiles_x = tiles_x_;
    src.tiles_y = tiles_y_;
    src.tiles_done = tiles_done_;
    src.preview = has_preview_ ? display.preview() : 0;
    return src;
  }
  bool hasImage() const { return mode_ != Mode::none; }
  ViewStats stats;

 private:
  enum class Mode { none, preview, full };
  static constexpr int kTile = 64;
  static constexpr double kBudgetMs = 30.0;  // render time per displayed frame while refining

  double timedMs(RenderBackend& r, const std::function<void()>& f) {
    double t0 = now();
    f();
    r.finish();  // so the time is the GPU's, not the time to queue the commands
    return (now() - t0) * 1e3;
  }
  void startFull(RenderBackend& r, const Session& session, bool has_preview) {
    const RenderParams& p = session.params();
    r.setTransferFunction(session, p);  // the full step's opacity correction
    r.clear(p.image.x, p.image.y);
    mode_ = Mode::full;
    has_preview_ = has_preview;
    passes_ = tiles_done_ = 0;
    tiles_x_ = (p.image.x + kTile - 1) / kTile;
    tiles_y_ = (p.image.y + kTile - 1) / kTile;
    tiles_per_redraw_ = std::clamp(int(kBudgetMs / std::max(ms_per_pixel_ * kTile * kTile, 1e-6)), 1,
                                   tiles_x_ * tiles_y_);
    stats.width = p.image.x;
    stats.height = p.image.y;
    stats.scale = 1;
  }
  void renderTiles(RenderBackend& r, const Session& session, bool scripted) {
    const RenderParams& p = session.params();
    const int total = tiles_x_ * tiles_y_;
    const int budget = scripted ? total : tiles_per_redraw_;
    int rendered = 0;
    double ms = timedMs(r, [&] {
      if (tiles_done_ == 0 && budget >= total) {  // the whole frame at once
        r.addFrame(session, p, passes_, nullptr);
        rendered = total;
        ++passes_;
        return;
      }
      // Tiles differ a lot in cost (empty background against dense tissue), so the
      // estimate from the last batch can be far off: stop once the budget is spent
      // (finishing each tile, so that the clock sees the work).
      const double start = now();
      for (; rendered < budget && tiles_done_ < total; ++rendered, ++tiles_done_) {
        if (rendered > 0 && !scripted && (now() - start) * 1e3 >= kBudgetMs) break;
        int row_from_top = tiles_done_ / tiles_x_, column = tiles_done_ % tiles_x_;
        GlTile tile{column * kTile, (tiles_y_ - 1 - row_from_top) * kTile, kTile, kTile};  // GL rows go up
        r.addFrame(session, p, passes_, &tile);
        r.finish();
      }
      if (tiles_done_ == total) {
        tiles_done_ = 0;
        ++passes_;
      }
    });
    double per_tile = ms / std::max(rendered, 1);
    ms_per_pixel_ = per_tile / (kTile * kTile);
    stats.frame_ms = per_tile * total;
    stats.progress = double(tiles_done_) / total;
    tiles_per_redraw_ = std::clamp(int(kBudgetMs / std::max(per_tile, 1e-6)), 1, total);
  }
  void renderPreview(RenderBackend& backend, const Session& session, const UiState& ui) {
    static const int kFixed[] = {0, 1, 2, 4, 8};
    int scale = ui.interactive_scale > 0 ? kFixed[ui.interactive_scale] : auto_scale_;
    Scene r = session.scene();
    r.image.width = std::max(1, r.image.width / scale);
    r.image.height = std::max(1, r.image.height / scale);
    if (ui.coarse_step) r.render.step = std::min(100.0, r.render.step * 2.0);
    RenderParams p = makeRenderParams(r, session.volume());  // the scene already validated
    backend.setTransferFunction(session, p);
    backend.clear(p.image.x, p.image.y);
    double ms = timedMs(backend, [&] { backend.addFrame(session, p, 0, nullptr); });
    ms_per_pixel_ = ms / (double(p.image.x) * p.image.y);
    // Adaptive: aim for 10..40 ms per preview frame.
    if (ui.interactive_scale == 0) {
      if (ms > 40.0 && auto_scale_ < 16) auto_scale_ *= 2;
      else if (ms < 10.0 && auto_scale_ > 1) auto_scale_ /= 2;
    }
    mode_ = Mode::preview;
    passes_ = 0;
    stats.frame_ms = ms;
    stats.progress = 0.0;
    stats.width = p.image.x;
    stats.height = p.image.y;
    stats.scale = scale;
  }

  Mode mode_ = Mode::none;
  std::uint64_t revision_ = ~std::uint64_t(0);
  bool has_preview_ = false;
  int passes_ = 0, tiles_done_ = 0, tiles_x_ = 1, tiles_y_ = 1, tiles_per_redraw_ = 1;
  int auto_scale_ = 4;
  double ms_per_pixel_ = 1e-5;
};

// Mouse navigation over the render (not over a panel): left orbit, right/middle pan, wheel zoom.
class Navigator {
 public:
  void update(Scene& scene, const Volume& volume) {
    const ImGuiIO& io = ImGui::GetIO();
    if (button_ < 0 && !io.WantCaptureMouse)
      for (int b = 0; b < 3; ++b)
        if (ImGui::IsMouseClicked(b)) button_ = b;
    if (button_ >= 0) {
      if (!ImGui::IsMouseDown(button_)) {
        button_ = -1;
      } else if (io.MouseDelta.x != 0.0f || io.MouseDelta.y != 0.0f) {
        if (button_ == 0)
          orbit(scene, volume, io.MouseDelta.x, io.MouseDelta.y);
        else
          pan(scene, volume, io.MouseDelta.x, io.MouseDelta.y, io.DisplaySize.y);
      }
    }
    if (!io.WantCaptureMouse && io.MouseWheel != 0.0f) zoom(scene, volume, io.MouseWheel);
  }

 private:
  int button_ = -1;
};

}  // namespace

int runViewer(const ViewerOptions& options) {
  const bool scripted = !options.screenshot.empty() || options.quit_after_frames > 0;

  // Scripted runs read their input before any window opens: a bad file fails the same
  // way, with one line, with or without a display.
  std::optional<LoadedInput> initial;
  if (scripted) {
    if (options.input.empty()) throw Error("view --screenshot needs an INPUT (a volume or scene) to render");
    initial = loadInput(options.input, 0, 0);
    if (options.quit_after_frames > 0) initial->scene.render.frames = options.quit_after_frames;
  }

  glfwSetErrorCallback(onGlfwError);
  if (!glfwInit())
    throw Error("cannot open the viewer window: " + (g_glfw_error.empty() ? std::string("GLFW failed") : g_glfw_error) +
                " (the viewer needs a display; without one, use 'voxray render' or xvfb-run)");
  GlfwLibrary glfw_library;
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 4);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 5);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  // A scripted window is exactly the scene's image; an interactive one has room for panels.
  int width = scripted ? initial->scene.image.width : 1280;
  int height = scripted ? initial->scene.image.height : 800;
  if (scripted) glfwWindowHint(GLFW_RESIZABLE, GLFW_FALSE);
  Window window;
  window.handle = glfwCreateWindow(width, height, "voxray", nullptr, nullptr);
  if (!window.handle) throw Error("cannot create an OpenGL 4.5 core window: " + g_glfw_error);
  glfwMakeContextCurrent(window.handle);
  glfwSwapInterval(scripted ? 0 : 1);
  glfwSetDropCallback(window.handle, onDrop);
  glfwSetKeyCallback(window.handle, onKey);  // before ImGui's backend, which chains to it

  IMGUI_CHECKVERSION();
  ImGui::CreateContext();
  ImGuiContextGuard imgui;
  ImGui::GetIO().IniFilename = nullptr;  // no imgui.ini dropped into the working folder
  ImGui::StyleColorsDark();
  imgui.glfw = ImGui_ImplGlfw_InitForOpenGL(window.handle, true);
  imgui.gl = ImGui_ImplOpenGL3_Init("#version 450 core");
  if (!imgui.glfw || !imgui.gl) throw Error("cannot start Dear ImGui on this OpenGL context");

  // The renderer: GL on a hardware GPU, the CPU on a software GL (render_backend.h).
  auto makeBackend = [&](RendererChoice choice) {
    bool cpu = choice == RendererChoice::cpu || (choice == RendererChoice::automatic && isSoftwareGl());
    if (cpu) return makeCpuBackend();
    return makeGlBackend(std::make_unique<GlRenderer>());  // throws unless the context is 4.5 core
  };
  const RendererChoice choice = parseRendererChoice(options.renderer);
  std::unique_ptr<RenderBackend> renderer = makeBackend(choice);
  DisplayPass display;
  Session session;
  UiState ui;
  ui.renderer = ui.renderer_in_use = int(choice);
  ui.renderer_description = renderer->description();
  RecentFiles recent;
  Refiner refiner;
  Navigator navigator;
  if (!scripted) recent.load();

  auto adopt = [&](LoadedInput&& in) {
    renderer->setVolume(in.volume);  // throws, keeping the previous volume, when it does not fit
    std::string name = in.input.filename().string();
    recent.add(in.input, !scripted);
    session.adopt(std::move(in));
    glfwSetWindowTitle(window.handle, ("voxray - " + name).c_str());
  };
  auto open = [&](const std::string& path) {
    try {
      int fbw = 0, fbh = 0;
      glfwGetFramebufferSize(window.handle, &fbw, &fbh);
      LoadedInput in = loadInput(path, fbw, fbh);
      if (in.scene.render.jitter && in.scene.render.frames == 1) in.scene.render.frames = kDefaultViewerFrames;
      adopt(std::move(in));
      ui.error.clear();
      ui.message = "opened " + path;
      ui.open_path = path;
    } catch (const std::exception& e) {
      ui.fail(e.what(), true);  // the previous volume stays
    }
  };
  if (initial) {
    adopt(std::move(*initial));
    initial.reset();
  } else if (!options.input.empty()) {
    open(options.input);
  }

  std::string pending_screenshot = options.screenshot;
  double last_edit = -1e9;
  double last_swap = -1.0;
  while (!glfwWindowShouldClose(window.handle) && !ui.request_quit) {
    // Idle when nothing is left to refine: wait for input instead of spinning.
    if (!scripted && refiner.done(session) && pending_screenshot.empty())
      glfwWaitEventsTimeout(0.25);
    else
      glfwPollEvents();
    if (!g_dropped_files.empty()) {
      ui.request_open = g_dropped_files.back();
      g_dropped_files.clear();
    }
    if (!ui.request_open.empty()) {
      open(ui.request_open);
      ui.request_open.clear();
    }

    int fbw = 0, fbh = 0;
    glfwGetFramebufferSize(window.handle, &fbw, &fbh);
    ImGui_ImplOpenGL3_NewFrame();
    ImGui_ImplGlfw_NewFrame();
    ImGui::NewFrame();

    handleShortcuts(ui, g_key_presses);
    g_key_presses.clear();
    if (session.hasVolume()) {
      Scene edit = session.scene();
      // The render follows the framebuffer, and the scene records it, so a saved scene
      // reproduces the view. A scripted run keeps the scene's own size.
      if (!scripted && fbw > 0 && fbh > 0) {
        edit.image.width = fbw;
        edit.image.height = fbh;
      }
      if (!scripted) navigator.update(edit, session.volume());
      if (ui.request_reset_view) edit.camera = session.homeCamera();
      drawPanels(edit, session, recent, ui, refiner.stats);
      std::string error;
      if (session.applyEdit(edit, error)) {
        last_edit = now();
      } else if (!error.empty()) {
        ui.fail(error, false);  // rejected: the scene keeps its last valid value
      }
    } else {
      Scene none;
      drawPanels(none, session, recent, ui, refiner.stats);
    }
    ui.request_reset_view = false;
    drawOverlays(session, ui, refiner.stats);

    if (ui.request_save_scene) {
      ui.request_save_scene = false;
      try {
        saveScene(session.scene(), ui.scene_path);
        ui.error.clear();
        ui.message = "saved scene " + ui.scene_path;
      } catch (const std::exception& e) {
        ui.fail(e.what(), true);
      }
    }
    if (ui.request_screenshot) {
      ui.request_screenshot = false;
      if (session.hasVolume()) pending_screenshot = ui.screenshot_path;  // written once refined
    }

    if (ui.renderer != ui.renderer_in_use) {  // chosen in the Rendering panel
      try {
        std::unique_ptr<RenderBackend> next = makeBackend(RendererChoice(ui.renderer));
        if (session.hasVolume()) next->setVolume(session.volume());  // throws when it does not fit
        renderer = std::move(next);
        ui.renderer_in_use = ui.renderer;
        ui.renderer_description = renderer->description();
        refiner.restart();
      } catch (const std::exception& e) {
        ui.renderer = ui.renderer_in_use;  // keep the one that works
        ui.fail(e.what(), true);
      }
    }
    try {
      refiner.step(*renderer, display, session, ui, now() - last_edit < kSettleSeconds, scripted);
    } catch (const std::exception& e) {
      if (scripted) throw;
      ui.fail(e.what(), true);
    }

    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    glViewport(0, 0, fbw, fbh);
    glClearColor(0.12f, 0.12f, 0.14f, 1.0f);
    glClear(GL_COLOR_BUFFER_BIT);
    if (session.hasVolume() && refiner.hasImage() && fbw > 0 && fbh > 0)
      display.draw(refiner.source(*renderer, display), fbw, fbh);
    ImGui::Render();
    ImGui_ImplOpenGL3_RenderDrawData(ImGui::GetDrawData());
    glfwSwapBuffers(window.handle);
    {  // the display rate the user sees, while refining or interacting (idle waits excluded)
      double t = now();
      if (!refiner.done(session) && last_swap > 0.0) {
        double ms = (t - last_swap) * 1e3;
        refiner.stats.display_ms = refiner.stats.display_ms > 0.0 ? 0.8 * refiner.stats.display_ms + 0.2 * ms : ms;
      }
      last_swap = t;
    }

    if (refiner.done(session) && (!pending_screenshot.empty() || scripted)) {
      if (!pending_screenshot.empty()) {
        try {
          const RenderParams& p = session.params();
          Image image = readAccumulation(renderer->sumTexture(), p.image.x, p.image.y, refiner.frames());
          writePngAtomic(pending_screenshot, image.width, image.height, toRgba8(image));
          ui.error.clear();
          ui.message = "saved screenshot " + pending_screenshot;
        } catch (const std::exception& e) {
          if (scripted) throw;
          ui.fail(e.what(), true);
        }
        pending_screenshot.clear();
      }
      if (scripted) {
        // Tests (and scripts) can ask for the scene the viewer would save.
        if (const char* path = std::getenv("VOXRAY_VIEWER_SAVE_SCENE"); path && *path)
          saveScene(session.scene(), path);
        return 0;
      }
    }
  }
  return 0;
}

}  // namespace voxray
