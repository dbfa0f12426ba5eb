#pragma once
// Layout of a headerless raw volume file (scene key `volume.raw`).
#include <array>
#include <cstdint>

#include <glm/glm.hpp>

#include "core/volume.h"

namespace voxray {

struct RawLayout {
  std::array<std::int64_t, 3> dims{0, 0, 0};
  ScalarType type = ScalarType::u8;
  bool big_endian = false;
  glm::dvec3 spacing{1.0};
  std::uint64_t offset = 0;  // bytes to skip before the first voxel
};

}  // namespace voxray
