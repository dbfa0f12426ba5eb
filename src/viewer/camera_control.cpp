#include "viewer/camera_control.h"

#include <algorithm>
#include <cmath>

#include <glm/gtc/quaternion.hpp>

namespace voxray::viewer {

namespace {

// An orthonormal frame of the camera as the marcher builds it (DESIGN.md §5).
struct Frame {
  glm::dvec3 forward, right, up;
};

Frame frameOf(const ResolvedCamera& cam) {
  Frame f;
  f.forward = glm::normalize(cam.target - cam.position);
  f.right = glm::cross(f.forward, cam.up);
  if (glm::length(f.right) < 1e-9) f.right = glm::cross(f.forward, glm::dvec3(0, 1, 0));  // as makeRenderParams does
  f.right = glm::normalize(f.right);
  f.up = glm::cross(f.right, f.forward);
  return f;
}

void store(Scene& scene, const ResolvedCamera& cam) {
  scene.camera.position = cam.position;
  scene.camera.target = cam.target;
  scene.camera.up = cam.up;
}

}  // namespace

void orbit(Scene& scene, const Volume& volume, double dx, double dy) {
  ResolvedCamera cam = resolveCamera(scene, volume);
  if (glm::length(cam.target - cam.position) == 0) return;
  Frame f = frameOf(cam);
  // Free orbit: yaw about the view's up, pitch about its right; the up vector turns with
  // the camera, so there is no pole to get stuck at. 0.3 degrees per pixel.
  const double k = glm::radians(0.3);
  glm::dquat q = glm::angleAxis(-dx * k, f.up) * glm::angleAxis(-dy * k, f.right);
  cam.position = cam.target + q * (cam.position - cam.target);
  cam.up = glm::normalize(q * f.up);
  store(scene, cam);
}

void pan(Scene& scene, const Volume& volume, double dx, double dy, double view_height) {
  ResolvedCamera cam = resolveCamera(scene, volume);
  if (glm::length(cam.target - cam.position) == 0 || view_height <= 0) return;
  Frame f = frameOf(cam);
  // World units per pixel at the target's depth, so the point under the mouse follows it.
  double per_pixel = scene.camera.projection == Projection::orthographic
                         ? cam.ortho_height / view_height
                         : 2.0 * glm::length(cam.target - cam.position) *
                               std::tan(glm::radians(scene.camera.fov_deg) * 0.5) / view_height;
  glm::dvec3 shift = -f.right * (dx * per_pixel) + f.up * (dy * per_pixel);
  cam.position += shift;
  cam.target += shift;
  cam.up = f.up;
  store(scene, cam);
}

void zoom(Scene& scene, const Volume& volume, double steps) {
  ResolvedCamera cam = resolveCamera(scene, volume);
  double factor = std::pow(0.9, steps);
  if (scene.camera.projection == Projection::orthographic) {
    scene.camera.ortho_height = std::max(cam.ortho_height * factor, 1e-6);
    return;
  }
  auto bounds = volume.worldBounds();
  double min_distance = 1e-3 * glm::length(bounds[1] - bounds[0]);
  glm::dvec3 offset = cam.position - cam.target;
  double distance = std::max(glm::length(offset) * factor, min_distance);
  cam.position = cam.target + glm::normalize(offset) * distance;
  store(scene, cam);
}

std::optional<glm::dvec2> projectToView(const RenderParams& p, glm::dvec3 world, glm::dvec2 size) {
  glm::dvec3 d = world - glm::dvec3(p.cameraPosition);
  glm::dvec3 forward(p.cameraForward), right(p.cameraRight), up(p.cameraUp);
  double tan_half = p.cameraForward.w, aspect = p.cameraRight.w, ortho_height = p.cameraUp.w;
  double u, v;
  if (p.cameraPosition.w != 0.0f) {  // orthographic
    u = glm::dot(d, right) / (ortho_height * aspect * 0.5);
    v = glm::dot(d, up) / (ortho_height * 0.5);
  } else {
    double z = glm::dot(d, forward);
    if (z <= 1e-9) return std::nullopt;
    u = glm::dot(d, right) / (z * tan_half * aspect);
    v = glm::dot(d, up) / (z * tan_half);
  }
  return glm::dvec2((u + 1.0) * 0.5 * size.x, (1.0 - v) * 0.5 * size.y);
}

std::vector<glm::dvec3> clipPlaneOutline(const Volume& volume, glm::dvec4 plane, ClipSpace space) {
  glm::dvec3 n(volume.dims[0], volume.dims[1], volume.dims[2]);
  glm::dmat4 world_from_index = volume.worldFromIndex();
  auto corner = [&](int bits) {  // index-space corner of the box [-0.5, n-0.5]^3
    return glm::dvec3(bits & 1 ? n.x - 0.5 : -0.5, bits & 2 ? n.y - 0.5 : -0.5, bits & 4 ? n.z - 0.5 : -0.5);
  };
  auto toWorld = [&](glm::dvec3 index) { return glm::dvec3(world_from_index * glm::dvec4(index, 1.0)); };
  // The plane function is affine in the index coordinate in both spaces, so each box edge
  // that it changes sign along is cut where linear interpolation says.
  auto f = [&](glm::dvec3 index) {
    glm::dvec3 p = space == ClipSpace::texture ? (index + 0.5) / n : toWorld(index);
    return glm::dot(glm::dvec3(plane), p) + plane.w;
  };
  std::vector<glm::dvec3> points;
  for (int a = 0; a < 8; ++a)
    for (int axis = 0; axis < 3; ++axis) {
      int b = a | (1 << axis);
      if (b == a) continue;
      glm::dvec3 pa = corner(a), pb = corner(b);
      double fa = f(pa), fb = f(pb);
      if ((fa < 0) == (fb < 0) || fa == fb) continue;
      glm::dvec3 cut = toWorld(pa + (pb - pa) * (fa / (fa - fb)));
      // A plane through a corner cuts its three edges at the same point: keep one.
      bool seen = std::any_of(points.begin(), points.end(),
                              [&](const glm::dvec3& q) { return glm::length(q - cut) < 1e-9; });
      if (!seen) points.push_back(cut);
    }
  if (points.size() < 3) return {};
  // Order the (convex) cut around its centre, in the plane's own 2D frame.
  glm::dvec3 centre(0.0);
  for (const auto& p : points) centre += p;
  centre /= double(points.size());
  glm::dvec3 normal(0.0);
  for (std::size_t i = 0; i < points.size() && glm::length(normal) < 1e-12; ++i)
    for (std::size_t j = i + 1; j < points.size() && glm::length(normal) < 1e-12; ++j)
      normal = glm::cross(points[i] - centre, points[j] - centre);
  if (glm::length(normal) < 1e-12) return {};
  glm::dvec3 e1 = glm::normalize(points[0] - centre);
  glm::dvec3 e2 = glm::normalize(glm::cross(glm::normalize(normal), e1));
  std::sort(points.begin(), points.end(), [&](const glm::dvec3& p, const glm::dvec3& q) {
    return std::atan2(glm::dot(p - centre, e2), glm::dot(p - centre, e1)) <
           std::atan2(glm::dot(q - centre, e2), glm::dot(q - centre, e1));
  });
  return points;
}

}  // namespace voxray::viewer
