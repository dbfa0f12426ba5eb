#include "core/empty_space.h"

#include "core/error.h"

#include <algorithm>
#include <cmath>
#include <limits>

namespace voxray {

BrickGrid buildBrickGrid(const Volume& volume, int shift) {
  VOXRAY_CHECK(shift >= 1 && shift <= 6);
  BrickGrid grid;
  grid.shift = shift;
  const int size = grid.size();
  const glm::ivec3 n(int(volume.dims[0]), int(volume.dims[1]), int(volume.dims[2]));
  grid.bricks = (n + (size - 1)) >> shift;
  grid.range.assign(std::size_t(grid.bricks.x) * grid.bricks.y * grid.bricks.z,
                    glm::vec2(std::numeric_limits<float>::infinity(), -std::numeric_limits<float>::infinity()));
  if (grid.range.empty()) return grid;  // an axis of no voxels: no bricks to fill
  const float infinity = std::numeric_limits<float>::infinity();
  // A brick's range takes its voxels and a one-voxel apron on every side. It is found axis by
  // axis, a plane at a time: each row's x windows, then those rows folded into the plane's
  // (y, x) bricks, then each plane into the bricks whose z window holds it. A voxel is read
  // 1 + 2/size times on average (neighbouring x windows share the apron), and the folds run over
  // contiguous arrays of a plane's bricks.
  const int bx_count = grid.bricks.x, by_count = grid.bricks.y;
  std::vector<float> row_lo(bx_count), row_hi(bx_count);
  std::vector<float> plane_lo(std::size_t(by_count) * bx_count), plane_hi(plane_lo.size());
  // The bricks whose window (the brick and its apron) holds voxel i of an axis of `count` bricks.
  auto bricksTouching = [&](int i, int count) {
    int b = i >> shift, lo = b, hi = b;
    if ((i & (size - 1)) == 0 && b > 0) lo = b - 1;
    if ((i & (size - 1)) == size - 1 && b + 1 < count) hi = b + 1;
    return glm::ivec2(lo, hi);
  };
  visitScalarType(volume.type, [&](auto tag) {
    using T = decltype(tag);
    const T* v = volume.voxels<T>();
    // Row windows [bx * size - 1, bx * size + size] along x. Integers are compared as they are
    // and converted once per window (the conversion keeps their order); NaN and Inf never show
    // (DESIGN: skipped), so float windows leave them out.
    auto rowWindows = [&](const T* row) {
      for (int bx = 0; bx < bx_count; ++bx) {
        const int i0 = std::max(0, bx * size - 1), i1 = std::min(n.x, (bx + 1) * size + 1);
        if constexpr (std::is_floating_point_v<T>) {
          float lo = infinity, hi = -infinity;
          for (int i = i0; i < i1; ++i) {
            const float x = float(row[i]);
            if (!std::isfinite(x)) continue;
            lo = std::min(lo, x), hi = std::max(hi, x);
          }
          row_lo[bx] = lo, row_hi[bx] = hi;
        } else {
          T lo = row[i0], hi = row[i0];
          for (int i = i0 + 1; i < i1; ++i) lo = std::min(lo, row[i]), hi = std::max(hi, row[i]);
          row_lo[bx] = float(lo), row_hi[bx] = float(hi);
        }
      }
    };
    for (int k = 0; k < n.z; ++k) {
      std::fill(plane_lo.begin(), plane_lo.end(), infinity);
      std::fill(plane_hi.begin(), plane_hi.end(), -infinity);
      for (int j = 0; j < n.y; ++j) {
        rowWindows(v + (std::size_t(k) * n.y + j) * n.x);
        const glm::ivec2 by = bricksTouching(j, by_count);
        for (int y = by.x; y <= by.y; ++y) {
          float* lo = &plane_lo[std::size_t(y) * bx_count];
          float* hi = &plane_hi[std::size_t(y) * bx_count];
          for (int bx = 0; bx < bx_count; ++bx) lo[bx] = std::min(lo[bx], row_lo[bx]), hi[bx] = std::max(hi[bx], row_hi[bx]);
        }
      }
      const glm::ivec2 bz = bricksTouching(k, grid.bricks.z);
      for (int z = bz.x; z <= bz.y; ++z) {
        glm::vec2* r = &grid.range[grid.index({0, 0, z})];
        for (std::size_t b = 0; b < plane_lo.size(); ++b) r[b] = {std::min(r[b].x, plane_lo[b]), std::max(r[b].y, plane_hi[b])};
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
