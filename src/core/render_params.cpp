#include "core/render_params.h"

#include <algorithm>
#include <cmath>

#include <glm/gtc/constants.hpp>

#include "core/error.h"
#include "core/memory_budget.h"
#include "core/transfer_function.h"

namespace voxray {

ResolvedCamera resolveCamera(const Scene& scene, const Volume& volume) {
  const CameraDesc& cam = scene.camera;
  auto bounds = volume.worldBounds();
  glm::dvec3 center = 0.5 * (bounds[0] + bounds[1]);
  double radius = 0.5 * glm::length(bounds[1] - bounds[0]);
  ResolvedCamera out;
  out.target = cam.target.value_or(center);
  // Default view: from the front (-y), head (+z) up, as a radiologist's coronal view.
  out.up = cam.up.value_or(glm::dvec3(0, 0, 1));
  double half_fov = glm::radians(cam.fov_deg) * 0.5;
  double aspect = double(scene.image.width) / double(scene.image.height);
  // Distance at which the bounding sphere fits both the vertical and horizontal fov.
  double fit_half = std::atan(std::tan(half_fov) * std::min(1.0, aspect));
  double distance = radius / std::sin(fit_half);
  out.position = cam.position.value_or(out.target - glm::dvec3(0, distance, 0));
  const glm::dvec3 view = out.target - out.position;
  if (!cam.up && glm::length(view) > 0.0 && glm::length(glm::cross(glm::normalize(view), out.up)) < 1e-9)
    out.up = glm::dvec3(0, 1, 0);  // the default up (+z) is parallel to a view the user chose along z
  double fit_height = 2.0 * radius / std::min(1.0, aspect);
  out.ortho_height = cam.ortho_height.value_or(fit_height);
  return out;
}

namespace {

// The longest chord of the volume box in world units: its longest diagonal (the box is a
// parallelepiped spanned by the index axes), the longest stretch a ray can march.
double longestChord(const Volume& volume) {
  const glm::dmat3 axes = glm::dmat3(volume.worldFromIndex()) *
                          glm::dmat3(glm::dvec3(volume.dims[0], 0, 0), glm::dvec3(0, volume.dims[1], 0),
                                     glm::dvec3(0, 0, volume.dims[2]));
  double longest = 0.0;
  for (double sx : {-1.0, 1.0})
    for (double sy : {-1.0, 1.0}) longest = std::max(longest, glm::length(sx * axes[0] + sy * axes[1] + axes[2]));
  return longest;
}

}  // namespace

void checkImageBudget(const Scene& scene) {
  const std::uint64_t pixels = std::uint64_t(scene.image.width) * std::uint64_t(scene.image.height);
  if (const std::string over = overBudget(pixels * kImageBytesPerPixel); !over.empty())
    throw Error("image " + std::to_string(scene.image.width) + " x " + std::to_string(scene.image.height) + " (" +
                std::to_string(kImageBytesPerPixel) + " bytes a pixel): its buffers " + over +
                "; render a smaller --size");
}

RenderParams makeRenderParams(const Scene& scene, const Volume& volume, std::vector<std::string>* warnings) {
  checkImageBudget(scene);
  RenderParams p{};
  glm::dmat4 world_from_index = volume.worldFromIndex();
  glm::dmat4 index_from_world = glm::inverse(world_from_index);
  p.worldFromIndex = glm::mat4(world_from_index);
  p.indexFromWorld = glm::mat4(index_from_world);
  p.gradientToWorld = glm::mat4(glm::transpose(glm::dmat3(index_from_world)));

  const ResolvedCamera cam = resolveCamera(scene, volume);
  glm::dvec3 forward = cam.target - cam.position;
  if (glm::length(forward) == 0) throw Error("scene key 'camera.target' equals camera.position; the view has no direction");
  forward = glm::normalize(forward);
  glm::dvec3 right = glm::cross(forward, cam.up);
  if (glm::length(right) < 1e-9)
    throw Error("scene key 'camera.up' is parallel to the view direction; pick another up vector");
  right = glm::normalize(right);
  glm::dvec3 up = glm::cross(right, forward);
  double aspect = double(scene.image.width) / double(scene.image.height);
  bool ortho = scene.camera.projection == Projection::orthographic;
  p.cameraPosition = glm::vec4(glm::vec3(cam.position), ortho ? 1.0f : 0.0f);
  p.cameraForward = glm::vec4(glm::vec3(forward), float(std::tan(glm::radians(scene.camera.fov_deg) * 0.5)));
  p.cameraRight = glm::vec4(glm::vec3(right), float(aspect));
  p.cameraUp = glm::vec4(glm::vec3(up), float(cam.ortho_height));

  double step = scene.render.step * volume.smallestSpacing();
  // A tiny step on a long, thin box would take millions of samples per ray: cap them.
  const double chord = longestChord(volume);
  if (chord / step > double(kMaxSamplesPerRay)) {
    const double capped = chord / double(kMaxSamplesPerRay);
    if (warnings) {
      char text[256];
      std::snprintf(text, sizeof text,
                    "render.step %g would take up to %.0f samples along a ray; raised to %g (at most %d samples "
                    "per ray)",
                    scene.render.step, std::ceil(chord / step), capped / volume.smallestSpacing(), kMaxSamplesPerRay);
      warnings->push_back(text);
    }
    step = capped;
  }
  p.dims = glm::vec4(float(volume.dims[0]), float(volume.dims[1]), float(volume.dims[2]), float(step));
  p.background = glm::vec4(scene.image.background);

  glm::dvec2 tf_range = transferRange(scene.tf, volume.range);
  double largest_extent = std::max({volume.worldExtent().x, volume.worldExtent().y, volume.worldExtent().z});
  double iso = scene.render.iso_value.value_or(0.5 * (volume.range[0] + volume.range[1]));
  p.march = glm::vec4(float(scene.render.early_exit), scene.render.jitter ? 1.0f : 0.0f, float(step / largest_extent),
                      float(iso));
  double unit = scene.tf.unit_distance.value_or(volume.smallestSpacing());
  p.tfRange = glm::vec4(float(tf_range[0]), float(tf_range[1]), float(1.0 / (tf_range[1] - tf_range[0])), float(unit));

  const ShadingDesc& sh = scene.shading;
  p.shadingTerms = glm::vec4(float(sh.ambient), float(sh.diffuse), float(sh.specular), float(sh.shininess));
  p.shadingControl = glm::vec4(float(sh.threshold.value_or(volume.range[0])), float(sh.gradient_h),
                               scene.light.headlight ? 1.0f : 0.0f, sh.enabled ? 1.0f : 0.0f);
  p.lightColor = glm::vec4(glm::vec3(scene.light.color * scene.light.intensity), 1.0f);
  p.lightPosition = glm::vec4(glm::vec3(scene.light.position.value_or(cam.position)), 1.0f);

  p.mode = glm::ivec4(int(scene.render.mode),
                      scene.render.interpolation == Interpolation::nearest ? kInterpNearest : kInterpLinear,
                      int(scene.clip.planes.size()), 1);
  p.image = glm::ivec4(scene.image.width, scene.image.height, scene.render.frames, 0);
  p.dataRange = glm::vec4(float(volume.range[0]), float(volume.range[1]), 0.0f, 0.0f);

  // Clip planes to index space. A plane n·q + d over q = M·i + m (M linear, m offset)
  // becomes (Mᵀn)·i + (n·m + d).
  glm::dmat4 space_from_index = world_from_index;
  if (scene.clip.space == ClipSpace::texture) {
    // texture = (index + 0.5) / n
    glm::dvec3 n(volume.dims[0], volume.dims[1], volume.dims[2]);
    space_from_index = glm::dmat4(1.0);
    for (int a = 0; a < 3; ++a) {
      space_from_index[a][a] = 1.0 / n[a];
      space_from_index[3][a] = 0.5 / n[a];
    }
  }
  for (std::size_t k = 0; k < scene.clip.planes.size(); ++k) {
    glm::dvec4 plane = scene.clip.planes[k];
    glm::dvec4 in_index = glm::transpose(space_from_index) * plane;
    // Normalise so that the plane's value is a distance in voxels (keeps float well scaled).
    double len = glm::length(glm::dvec3(in_index));
    p.clipPlanes[k] = glm::vec4(in_index / (len > 0 ? len : 1.0));
  }
  static_assert(int(RenderMode::composite) == kModeComposite && int(RenderMode::isosurface) == kModeIsosurface);
  return p;
}


ResolvedCamera turntableCamera(const ResolvedCamera& start, int frame, int frames) {
  if (frame % frames == 0) return start;  // exactly the scene's own camera
  const double angle = 2.0 * glm::pi<double>() * double(frame) / double(frames);
  const glm::dvec3 axis = glm::normalize(start.up);
  const glm::dvec3 offset = start.position - start.target;
  // Rodrigues' rotation of the offset about the axis (right-handed).
  const glm::dvec3 rotated = offset * std::cos(angle) + glm::cross(axis, offset) * std::sin(angle) +
                             axis * glm::dot(axis, offset) * (1.0 - std::cos(angle));
  ResolvedCamera out = start;
  out.position = start.target + rotated;
  return out;
}

void setSceneCamera(Scene& scene, const ResolvedCamera& camera) {
  scene.camera.position = camera.position;
  scene.camera.target = camera.target;
  scene.camera.up = camera.up;
  scene.camera.ortho_height = camera.ortho_height;
}

}  // namespace voxray
