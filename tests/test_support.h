#pragma once
// Shared helpers for the tests: procedural volumes whose values are known in closed
// form, one call that renders a scene on the CPU, and a fixture with a scratch folder.
#include <gtest/gtest.h>

#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>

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

// Looking along +x at a volume with step 1: every sample falls on a voxel centre and each
// pixel sees one voxel row. TF: grey ramp over [0, 100], opaque.
inline Scene alongTheRows(const Volume& v, RenderMode mode) {
  Scene s;
  s.render.mode = mode;
  s.render.step = 1.0;
  s.render.jitter = false;
  s.tf.range = glm::dvec2(0.0, 100.0);
  s.tf.color_points = {{0.0, 0, 0, 0}, {100.0, 1, 1, 1}};
  s.tf.opacity_points = {{0.0, 1.0}, {100.0, 1.0}};
  s.image.width = int(v.dims[1]);
  s.image.height = int(v.dims[2]);
  lookAlongAxis(s, v, 0, double(v.dims[2]));
  return s;
}

// MIP (extreme 100) or MinIP (extreme 0) of 12 x 6 x 5 random values in [10, 90) with a
// wall of the extreme at x = kWall .. kWall + 2, seen along the rows without brick leaps:
// a ray can stop after kWall + 1 samples. Three voxels thick so that a texture unit's
// filter, whose weights are coarse (8 bits on llvmpipe), also reaches the extreme
// exactly, at the latest in the middle.
inline constexpr int kWall = 3;
struct WallCase {
  float extreme;
  Volume volume;
  Scene scene;
  RenderParams params;
  TransferTable table;
};
inline WallCase wallCase(RenderMode mode) {
  WallCase c;
  c.extreme = mode == RenderMode::mip ? 100.0f : 0.0f;
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(10.0f, 90.0f);
  c.volume = proceduralVolume({12, 6, 5}, [&](int i, int, int) { return i >= kWall && i <= kWall + 2 ? c.extreme : u(rng); });
  c.scene = alongTheRows(c.volume, mode);
  c.params = makeRenderParams(c.scene, c.volume);
  c.params.mode.w = 0;  // no brick leaps: only the stop
  c.table = bakeTransferFunction(c.scene.tf, c.volume.range);
  return c;
}

inline Image render(const Volume& v, const Scene& s, int threads = 0, RenderStats* stats = nullptr) {
  TransferTable table = bakeTransferFunction(s.tf, v.range);
  return renderCpu(v, makeRenderParams(s, v), table, threads, stats);
}

// A fresh folder per test (named after the process and the test), removed afterwards.
class ScratchDirTest : public ::testing::Test {
 protected:
  explicit ScratchDirTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           (prefix_ + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string write(const std::string& name, const std::string& content) const {
    std::filesystem::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }
  std::filesystem::path dir_;

 private:
  std::string prefix_;
};

}  // namespace voxray::test
