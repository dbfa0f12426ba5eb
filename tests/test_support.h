#pragma once
// Shared helpers for the tests: procedural volumes whose values are known in closed
// form, and one call that renders a scene on the CPU.
#include <cmath>
#include <functional>

#include "core/render_params.h"
#include "core/scene.h"
#include "core/transfer_function.h"
#include "cpu/cpu_renderer.h"

namespace voxray::test {

// A float32 volume with value f(i, j, k) at each voxel centre.
inline Volume proceduralVolume(std::array<std::int64_t, 3> dims, const std::function<float(int, int, int)>& f,
                               glm::dvec3 spacing = glm::dvec3(1.0)) {
  Volume v = makeVolume(dims, ScalarType::f32, spacing);
  float* p = v.voxels<float>();
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) *p++ = f(i, j, k);
  computeRange(v);
  v.source = "procedural";
  return v;
}

// An orthographic camera looking along `axis` (0 x, 1 y, 2 z) through the centre of
// the world box, showing exactly `view_height` world units vertically.
inline void lookAlongAxis(Scene& s, const Volume& v, int axis, double view_height) {
  auto b = v.worldBounds();
  glm::dvec3 c = 0.5 * (b[0] + b[1]);
  glm::dvec3 dir(0.0);
  dir[axis] = 1.0;
  s.camera.projection = Projection::orthographic;
  s.camera.target = c;
  s.camera.position = c - dir * (2.0 * glm::length(b[1] - b[0]) + 1.0);
  s.camera.up = axis == 2 ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
  s.camera.ortho_height = view_height;
}

inline Image render(const Volume& v, const Scene& s, int threads = 0, RenderStats* stats = nullptr) {
  TransferTable table = bakeTransferFunction(s.tf, v.range);
  return renderCpu(v, makeRenderParams(s, v), table, threads, stats);
}

}  // namespace voxray::test
