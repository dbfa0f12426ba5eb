#include "core/empty_space.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace voxray {

BrickGrid buildBrickGrid(const Volume& volume) {
  BrickGrid grid;
  const glm::ivec3 n(int(volume.dims[0]), int(volume.dims[1]), int(volume.dims[2]));
  grid.bricks = (n + (kBrickSize - 1)) >> kBrickShift;
  grid.range.assign(std::size_t(grid.bricks.x) * grid.bricks.y * grid.bricks.z,
                    glm::vec2(std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()));
  visitScalarType(volume.type, [&](auto tag) {
    using T = decltype(tag);
    const T* v = volume.voxels<T>();
    // Each voxel widens its own brick and, at brick edges, the neighbours whose
    // one-voxel apron it lies in.
    auto bricksTouching = [](int i, int count) {
      int b = i >> kBrickShift, lo = b, hi = b;
      if ((i & (kBrickSize - 1)) == 0 && b > 0) lo = b - 1;
      if ((i & (kBrickSize - 1)) == kBrickSize - 1 && b + 1 < count) hi = b + 1;
      return glm::ivec2(lo, hi);
    };
    for (int k = 0; k < n.z; ++k) {
      glm::ivec2 bz = bricksTouching(k, grid.bricks.z);
      for (int j = 0; j < n.y; ++j) {
        glm::ivec2 by = bricksTouching(j, grid.bricks.y);
        const T* row = v + (std::size_t(k) * n.y + j) * n.x;
        for (int bx = 0; bx < grid.bricks.x; ++bx) {
          int i0 = std::max(0, bx * kBrickSize - 1), i1 = std::min(n.x, (bx + 1) * kBrickSize + 1);
          float lo = std::numeric_limits<float>::infinity(), hi = -lo;
          for (int i = i0; i < i1; ++i) {
            float x = float(row[i]);
            if constexpr (std::is_floating_point_v<T>) {
              if (!std::isfinite(x)) continue;  // NaN and Inf never show (DESIGN: skipped)
            }
            lo = std::min(lo, x);
            hi = std::max(hi, x);
          }
          for (int z = bz.x; z <= bz.y; ++z)
            for (int y = by.x; y <= by.y; ++y) {
              glm::vec2& r = grid.range[grid.index({bx, y, z})];
              r = {std::min(r.x, lo), std::max(r.y, hi)};
            }
        }
      }
    }
  });
  return grid;
}

std::vector<std::uint8_t> occupancy(const BrickGrid& grid, const TransferTable& tf, const RenderParams& params) {
  std::vector<std::uint8_t> occupied(grid.range.size(), 1);
  const int mode = params.mode.x;
  if (mode == kModeComposite) {
    // Prefix counts of table entries with alpha > 0: a value range [lo, hi] reads the
    // entries between floor(x(lo)) and ceil(x(hi)), x the table coordinate.
    std::vector<int> visible(TransferTable::kSize + 1, 0);
    for (int i = 0; i < TransferTable::kSize; ++i) visible[i + 1] = visible[i] + (tf.rgba[i].a > 0.0f);
    auto entry = [&](float value) {
      float x = std::clamp((value - tf.lo) * tf.scale, 0.0f, float(TransferTable::kSize - 1));
      return x;
    };
    for (std::size_t b = 0; b < grid.range.size(); ++b) {
      glm::vec2 r = grid.range[b];
      if (!(r.x <= r.y)) {
        occupied[b] = 0;  // no finite value
        continue;
      }
      int first = int(std::floor(entry(r.x))), last = int(std::ceil(entry(r.y)));
      occupied[b] = visible[last + 1] - visible[first] > 0;
    }
  } else if (mode == kModeIsosurface) {
    for (std::size_t b = 0; b < grid.range.size(); ++b) occupied[b] = grid.range[b].y >= params.march.w;
  } else if (mode == kModeAccumulate) {
    for (std::size_t b = 0; b < grid.range.size(); ++b) occupied[b] = grid.range[b].y > params.tfRange.x;
  }
  return occupied;
}

}  // namespace voxray
