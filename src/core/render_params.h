#pragma once
// RenderParams: every number the ray marcher needs, resolved once from a Scene and a
// Volume. Both renderers read this one block (the pattern of Open VKL's *Shared.h):
// the CPU marcher directly, the GL renderer as a std140 uniform buffer mirrored field
// by field in GLSL. Only vec4 / ivec4 / mat4 members, so the C++ layout is the std140
// layout; scalars are packed into named vec4 slots.
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "core/scene.h"
#include "core/volume.h"

namespace voxray {

// Values of RenderParams::mode.x and .y (shared with the shaders).
enum : int { kModeComposite = 0, kModeAccumulate, kModeMip, kModeMinip, kModeAverage, kModeIsosurface };
enum : int { kInterpLinear = 0, kInterpNearest = 1 };

struct alignas(16) RenderParams {
  glm::mat4 indexFromWorld;    // world point -> voxel index
  glm::mat4 worldFromIndex;
  glm::mat4 gradientToWorld;   // inverse-transpose of the linear part: index gradient -> world gradient
  glm::vec4 cameraPosition;    // xyz world; w: 0 perspective, 1 orthographic
  glm::vec4 cameraForward;     // xyz unit; w: tan(fov/2)
  glm::vec4 cameraRight;       // xyz unit; w: image aspect W/H
  glm::vec4 cameraUp;          // xyz unit; w: ortho height (world)
  glm::vec4 dims;              // xyz voxel counts; w: step Δ in world units
  glm::vec4 background;        // RGBA
  glm::vec4 march;             // x: early_exit  y: jitter (0/1)  z: accumulate weight  w: iso_value
  glm::vec4 tfRange;           // x: lo  y: hi  z: 1/(hi-lo)  w: unit distance
  glm::vec4 shadingTerms;      // x: ambient  y: diffuse  z: specular  w: shininess
  glm::vec4 shadingControl;    // x: threshold  y: gradient_h (voxels)  z: headlight (0/1)  w: shading on (0/1)
  glm::vec4 lightColor;        // rgb: light.color * light.intensity
  glm::vec4 lightPosition;     // xyz world (used when not a headlight)
  glm::ivec4 mode;             // x: render mode  y: interpolation  z: clip plane count  w: empty-space skipping (0/1)
  glm::ivec4 image;            // x: width  y: height  z: frames in total
  glm::vec4 dataRange;         // x: min  y: max voxel value: MIP stops at the max, MinIP at the min
  glm::vec4 clipPlanes[kMaxClipPlanes];  // index space: kept where dot(plane, (i,j,k,1)) < 0
};

// The most samples a ray takes: a step shorter than the volume box's longest diagonal
// divided by this is raised to it (with a warning), so that a tiny render.step on a long,
// thin box cannot stall a render. Mesa's llvmpipe ends a shader's loops after 65 535 passes
// in all (one count for every loop of an invocation), and GL composite makes up to two passes
// a sample (one to sample, one to shade; docs/RENDERING.md), so below half of that with room
// for the brick skips: a longer ray would stop early on GL and the renderers would disagree.
inline constexpr int kMaxSamplesPerRay = 30000;
// Bytes per pixel a picture may need at once, an upper bound for both renderers: GL holds
// its RGBA32F target, the rows read back and the image (16 bytes each) and two 4-byte
// sample counters (56); the CPU the image and its 8- or 16-bit copy for the file (24). A
// size over the memory budget is refused before anything is allocated.
inline constexpr int kImageBytesPerPixel = 64;

// Throws Error when the picture's buffers (kImageBytesPerPixel a pixel) exceed the memory
// budget. makeRenderParams checks it too; a front end may call it before loading the volume.
void checkImageBudget(const Scene& scene);

// Resolves defaults that depend on the volume (camera fit, ranges, unit distance)
// and converts everything to the spaces the marcher works in. Throws Error when the
// picture would not fit the memory budget; a step raised to kMaxSamplesPerRay adds a
// warning to `warnings`.
RenderParams makeRenderParams(const Scene& scene, const Volume& volume, std::vector<std::string>* warnings = nullptr);

// The camera the scene resolves to, in world coordinates (for `info` and the viewer).
struct ResolvedCamera {
  glm::dvec3 position, target, up;
  double ortho_height;
};
ResolvedCamera resolveCamera(const Scene& scene, const Volume& volume);

// Frame `frame` of a `frames`-frame turntable: the camera orbits its target about the line
// through the target along `up` (right-handed), 360°/frames apart, starting at `start`
// (frame 0 is `start` exactly). Target, up and the distance to the target do not change.
ResolvedCamera turntableCamera(const ResolvedCamera& start, int frame, int frames);
// Sets the scene's camera keys (position, target, up, ortho height) to `camera`.
void setSceneCamera(Scene& scene, const ResolvedCamera& camera);

}  // namespace voxray
