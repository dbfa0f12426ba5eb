#pragma once
// Reconstruction of the volume between voxel centres (DESIGN.md §5): trilinear or
// nearest in index space, coordinates clamped to the border, values in data units.
// Templated on the voxel type so that the per-sample loop reads native voxels
// without a conversion pass or a virtual call.
#include <algorithm>
#include <cmath>
#include <cstdint>

#include <glm/glm.hpp>

#include "core/volume.h"

namespace voxray {

template <typename T>
class VoxelSampler {
 public:
  explicit VoxelSampler(const Volume& volume)
      : data_(volume.voxels<T>()),
        stride_y_(std::int64_t(volume.dims[0])),
        stride_z_(std::int64_t(volume.dims[0]) * volume.dims[1]),
        max_(float(volume.dims[0] - 1), float(volume.dims[1] - 1), float(volume.dims[2] - 1)) {
    // The lower corner of a trilinear cell stops one voxel short of the border, so the
    // upper neighbour always exists and no per-sample select is needed: at p = n - 1 the
    // cell [n-2, n-1] with weight 1 gives the border voxel. A 1-voxel axis has no upper
    // neighbour: its offset is 0.
    for (int a = 0; a < 3; ++a) lower_max_[a] = int(std::max<std::int64_t>(volume.dims[a] - 2, 0));
    dx_ = volume.dims[0] > 1 ? 1 : 0;
    dy_ = volume.dims[1] > 1 ? stride_y_ : 0;
    dz_ = volume.dims[2] > 1 ? stride_z_ : 0;
  }

  float voxel(int i, int j, int k) const { return float(data_[i + j * stride_y_ + k * stride_z_]); }

  [[gnu::always_inline]] glm::vec3 clampToCentres(glm::vec3 p) const {
    return {std::min(std::max(p.x, 0.0f), max_.x), std::min(std::max(p.y, 0.0f), max_.y),
            std::min(std::max(p.z, 0.0f), max_.z)};
  }

  [[gnu::always_inline]] float nearest(glm::vec3 p) const {
    p = clampToCentres(p);
    return voxel(int(p.x + 0.5f), int(p.y + 0.5f), int(p.z + 0.5f));
  }

  [[gnu::always_inline]] float trilinear(glm::vec3 p) const {
    p = clampToCentres(p);
    int i = std::min(int(p.x), lower_max_.x), j = std::min(int(p.y), lower_max_.y), k = std::min(int(p.z), lower_max_.z);
    float fx = p.x - float(i), fy = p.y - float(j), fz = p.z - float(k);
    const std::int64_t dx = dx_, dy = dy_, dz = dz_;
    const T* b = data_ + i + j * stride_y_ + k * stride_z_;
    float c00 = lerp(float(b[0]), float(b[dx]), fx);
    float c10 = lerp(float(b[dy]), float(b[dy + dx]), fx);
    float c01 = lerp(float(b[dz]), float(b[dz + dx]), fx);
    float c11 = lerp(float(b[dz + dy]), float(b[dz + dy + dx]), fx);
    return lerp(lerp(c00, c10, fy), lerp(c01, c11, fy), fz);
  }

  [[gnu::always_inline]] float sample(glm::vec3 p, bool nearest_neighbour) const { return nearest_neighbour ? nearest(p) : trilinear(p); }

 private:
  static float lerp(float a, float b, float t) { return a + (b - a) * t; }

  const T* data_;
  std::int64_t stride_y_, stride_z_;
  std::int64_t dx_ = 0, dy_ = 0, dz_ = 0;  // offsets of the upper neighbours
  glm::vec3 max_;
  glm::ivec3 lower_max_{0};
};

}  // namespace voxray
