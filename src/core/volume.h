#pragma once
// A scalar volume in its native voxel type, with its geometry.
//
// Index space: voxel (i,j,k), i fastest in memory, centres at integers.
// World: p = origin + direction * diag(spacing) * index (DESIGN.md §5).
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

namespace voxray {

enum class ScalarType : std::uint8_t { u8, i8, u16, i16, u32, i32, f32, f64 };

// "uint8", "int16", "float32", ... (the names of `voxray info`).
const char* scalarTypeName(ScalarType type);
// Parses those names; returns nullopt for anything else.
std::optional<ScalarType> parseScalarType(const std::string& name);
std::size_t scalarTypeSize(ScalarType type);

// Calls f with a value-initialised object of the C++ type of `type`, so that one
// template serves every voxel type: visitScalarType(t, [&](auto tag) { using T = decltype(tag); });
template <typename F>
decltype(auto) visitScalarType(ScalarType type, F&& f) {
  switch (type) {
    case ScalarType::u8: return f(std::uint8_t{});
    case ScalarType::i8: return f(std::int8_t{});
    case ScalarType::u16: return f(std::uint16_t{});
    case ScalarType::i16: return f(std::int16_t{});
    case ScalarType::u32: return f(std::uint32_t{});
    case ScalarType::i32: return f(std::int32_t{});
    case ScalarType::f32: return f(float{});
    case ScalarType::f64: return f(double{});
  }
  return f(std::uint8_t{});
}

template <typename T> constexpr ScalarType scalarTypeOf();
template <> constexpr ScalarType scalarTypeOf<std::uint8_t>() { return ScalarType::u8; }
template <> constexpr ScalarType scalarTypeOf<std::int8_t>() { return ScalarType::i8; }
template <> constexpr ScalarType scalarTypeOf<std::uint16_t>() { return ScalarType::u16; }
template <> constexpr ScalarType scalarTypeOf<std::int16_t>() { return ScalarType::i16; }
template <> constexpr ScalarType scalarTypeOf<std::uint32_t>() { return ScalarType::u32; }
template <> constexpr ScalarType scalarTypeOf<std::int32_t>() { return ScalarType::i32; }
template <> constexpr ScalarType scalarTypeOf<float>() { return ScalarType::f32; }
template <> constexpr ScalarType scalarTypeOf<double>() { return ScalarType::f64; }

struct Volume {
  std::array<std::int64_t, 3> dims{0, 0, 0};
  ScalarType type = ScalarType::u8;
  glm::dvec3 spacing{1.0};
  glm::dvec3 origin{0.0};
  // Columns are the world directions of the index axes i, j, k (unit length).
  glm::dmat3 direction{1.0};
  std::vector<std::byte> data;  // dims[0]*dims[1]*dims[2] voxels of `type`, i fastest
  glm::dvec2 range{0.0, 0.0};   // min and max data value (NaN/Inf skipped)
  std::string source;           // file or folder it was read from, for messages

  std::int64_t voxelCount() const { return dims[0] * dims[1] * dims[2]; }
  std::size_t byteCount() const { return std::size_t(voxelCount()) * scalarTypeSize(type); }
  template <typename T> const T* voxels() const { return reinterpret_cast<const T*>(data.data()); }
  template <typename T> T* voxels() { return reinterpret_cast<T*>(data.data()); }

  // world = worldFromIndex * (i, j, k, 1)
  glm::dmat4 worldFromIndex() const;
  glm::dmat4 indexFromWorld() const;
  // Corners of the volume box [-0.5, n-0.5]^3 mapped to world, as an axis-aligned box.
  std::array<glm::dvec3, 2> worldBounds() const;
  // n * spacing per axis: the edge lengths of the volume box.
  glm::dvec3 worldExtent() const { return glm::dvec3(dims[0], dims[1], dims[2]) * spacing; }
  double smallestSpacing() const;
  double voxelValue(std::int64_t i, std::int64_t j, std::int64_t k) const;
};

// Allocates a zero-filled volume of the given type and size (dims must be positive).
Volume makeVolume(std::array<std::int64_t, 3> dims, ScalarType type, glm::dvec3 spacing = glm::dvec3(1.0));

// Recomputes volume.range from the voxels, skipping NaN and Inf. A volume with no
// finite value gets range [0, 0].
void computeRange(Volume& volume);

// Checks geometry before rendering: positive dims, finite positive spacing, an
// invertible direction matrix, data of the right size. Throws Error naming volume.source.
void validateVolume(const Volume& volume);

}  // namespace voxray
