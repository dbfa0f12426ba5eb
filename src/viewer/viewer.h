#pragma once
// The interactive viewer (`voxray view`): GLFW window + Dear ImGui panels on top of the
// OpenGL or CPU renderer and the core scene.
#include <string>

namespace voxray {

struct ViewerOptions {
  std::string input;             // volume or scene .json; empty: start with no volume
  std::string screenshot;        // when set: save the rendered image here ...
  int quit_after_frames = 0;     // ... after this many frames, then quit (scripted runs)
  std::string renderer = "auto"; // auto (CPU on a software OpenGL, else GL), gl or cpu
};

// Runs the viewer until the window closes. Returns the process exit code.
int runViewer(const ViewerOptions& options);

}  // namespace voxray
