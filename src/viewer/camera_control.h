#pragma once
// Mouse navigation around the camera target, and the projection the overlays use to
// draw world geometry (clip-plane outlines) exactly where the ray marcher puts it.
#include <optional>
#include <vector>

#include <glm/glm.hpp>

#include "core/render_params.h"
#include "core/scene.h"
#include "core/volume.h"

namespace voxray::viewer {

// Each takes the scene's camera (resolving defaults against the volume first) and writes
// an explicit position / target / up back, so a saved scene reproduces the view.
// dx, dy are mouse movements in window pixels (y down); view_height is the window height.
void orbit(Scene& scene, const Volume& volume, double dx, double dy);
void pan(Scene& scene, const Volume& volume, double dx, double dy, double view_height);
// steps > 0 zooms in (mouse wheel up).
void zoom(Scene& scene, const Volume& volume, double steps);

// Window position (pixels, y down, origin top-left) of a world point under the camera of
// `params`, for a view of `size` pixels; nullopt behind a perspective camera.
std::optional<glm::dvec2> projectToView(const RenderParams& params, glm::dvec3 world, glm::dvec2 size);

// The polygon (world points, in order around it) where clip plane `plane` cuts the
// volume box; empty when the plane misses the box.
std::vector<glm::dvec3> clipPlaneOutline(const Volume& volume, glm::dvec4 plane, ClipSpace space);

}  // namespace voxray::viewer
