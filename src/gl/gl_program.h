#pragma once
// Compiling and linking a vertex + fragment program, for the renderer and the viewer.
#include <string>

namespace voxray {

// Returns the GL program name. Throws Error naming `name` with the driver's log on one line.
unsigned linkGlProgram(const char* vertex_source, const char* fragment_source, const std::string& name);

}  // namespace voxray
