#include "core/volume.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "core/error.h"

namespace voxray {

namespace {
struct TypeInfo {
  ScalarType type;
  const char* name;
  std::size_t size;
};
constexpr TypeInfo kTypes[] = {
    {ScalarType::u8, "uint8", 1},   {ScalarType::i8, "int8", 1},     {ScalarType::u16, "uint16", 2},
    {ScalarType::i16, "int16", 2},  {ScalarType::u32, "uint32", 4},  {ScalarType::i32, "int32", 4},
    {ScalarType::f32, "float32", 4}, {ScalarType::f64, "float64", 8},
};
}  // namespace

const char* scalarTypeName(ScalarType type) { return kTypes[int(type)].name; }
std::size_t scalarTypeSize(ScalarType type) { return kTypes[int(type)].size; }

std::optional<ScalarType> parseScalarType(const std::string& name) {
  for (const TypeInfo& info : kTypes)
    if (name == info.name) return info.type;
  return std::nullopt;
}

glm::dmat4 Volume::worldFromIndex() const {
  glm::dmat3 linear = direction * glm::dmat3(glm::dvec3(spacing.x, 0, 0), glm::dvec3(0, spacing.y, 0),
                                             glm::dvec3(0, 0, spacing.z));
  glm::dmat4 m(linear);
  m[3] = glm::dvec4(origin, 1.0);
  return m;
}

glm::dmat4 Volume::indexFromWorld() const { return glm::inverse(worldFromIndex()); }

std::array<glm::dvec3, 2> Volume::worldBounds() const {
  glm::dmat4 m = worldFromIndex();
  glm::dvec3 lo(std::numeric_limits<double>::infinity()), hi(-std::numeric_limits<double>::infinity());
  for (int corner = 0; corner < 8; ++corner) {
    glm::dvec4 idx((corner & 1) ? dims[0] - 0.5 : -0.5, (corner & 2) ? dims[1] - 0.5 : -0.5,
                   (corner & 4) ? dims[2] - 0.5 : -0.5, 1.0);
    glm::dvec3 w = glm::dvec3(m * idx);
    lo = glm::min(lo, w);
    hi = glm::max(hi, w);
  }
  return {lo, hi};
}

double Volume::smallestSpacing() const { return std::min({spacing.x, spacing.y, spacing.z}); }

double Volume::voxelValue(std::int64_t i, std::int64_t j, std::int64_t k) const {
  std::size_t index = std::size_t((k * dims[1] + j) * dims[0] + i);
  return visitScalarType(type, [&](auto tag) -> double {
    using T = decltype(tag);
    return double(voxels<T>()[index]);
  });
}

Volume makeVolume(std::array<std::int64_t, 3> dims, ScalarType type, glm::dvec3 spacing) {
  VOXRAY_CHECK(dims[0] > 0 && dims[1] > 0 && dims[2] > 0);
  Volume v;
  v.dims = dims;
  v.type = type;
  v.spacing = spacing;
  v.data.assign(v.byteCount(), std::byte{0});
  return v;
}

void computeRange(Volume& volume) {
  double lo = std::numeric_limits<double>::infinity();
  double hi = -lo;
  visitScalarType(volume.type, [&](auto tag) {
    using T = decltype(tag);
    const T* p = volume.voxels<T>();
    std::int64_t n = volume.voxelCount();
    T tlo = std::numeric_limits<T>::max(), thi = std::numeric_limits<T>::lowest();
    bool any = false;
    for (std::int64_t i = 0; i < n; ++i) {
      T v = p[i];
      if constexpr (std::is_floating_point_v<T>) {
        if (!std::isfinite(v)) continue;
      }
      tlo = std::min(tlo, v);
      thi = std::max(thi, v);
      any = true;
    }
    if (any) {
      lo = double(tlo);
      hi = double(thi);
    }
  });
  if (lo > hi) lo = hi = 0.0;
  volume.range = {lo, hi};
}

void validateVolume(const Volume& volume) {
  const std::string& src = volume.source;
  for (int a = 0; a < 3; ++a)
    if (volume.dims[a] <= 0) throw fileError(src, "dimension " + std::to_string(a) + " is not positive");
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(volume.spacing[a]) || volume.spacing[a] <= 0.0)
      throw fileError(src, "spacing must be finite and positive (axis " + std::to_string(a) + " is " +
                               std::to_string(volume.spacing[a]) + ")");
  double det = glm::determinant(volume.direction);
  if (!std::isfinite(det) || std::abs(det) < 1e-6)
    throw fileError(src, "direction matrix is singular; the index axes must be independent");
  for (int a = 0; a < 3; ++a)
    if (!std::isfinite(volume.origin[a])) throw fileError(src, "origin is not finite");
  if (volume.data.size() != volume.byteCount())
    throw fileError(src, "holds " + std::to_string(volume.data.size()) + " bytes of voxels, expected " +
                             std::to_string(volume.byteCount()));
}

}  // namespace voxray
