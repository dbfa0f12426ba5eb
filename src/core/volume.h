#pragma once
// A scalar volume in its native voxel type, with its geometry.
//
// Index space: voxel (i,j,k), i fastest in memory, centres at integers.
// World: p = origin + direction * diag(spacing) * index (DESIGN.md §5).
#include <algorithm>
#include <array>
#include <cstddef>
#include <cstdint>
#include <memory>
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

// The voxel bytes of a volume. Usually owned (a std::vector), but it can also borrow
// memory that lives elsewhere, such as a numpy array handed in from Python, so that
// wrapping an array costs no copy; `owner` then keeps that memory alive. The interface
// is the part of std::vector the loaders use, so they fill it as they would a vector.
// Copies of a borrowing storage share the borrowed bytes; resize and assign always turn
// it into an owned buffer first.
class VoxelStorage {
 public:
  VoxelStorage() = default;
  VoxelStorage(std::vector<std::byte> owned) : owned_(std::move(owned)) {}
  VoxelStorage& operator=(std::vector<std::byte> owned) {
    owned_ = std::move(owned);
    borrowed_ = nullptr;
    borrowed_size_ = 0;
    owner_.reset();
    return *this;
  }
  static VoxelStorage borrow(std::byte* bytes, std::size_t size, std::shared_ptr<const void> owner) {
    VoxelStorage s;
    s.borrowed_ = bytes;
    s.borrowed_size_ = size;
    s.owner_ = std::move(owner);
    return s;
  }

  bool borrowed() const { return owner_ != nullptr; }
  std::byte* data() { return borrowed() ? borrowed_ : owned_.data(); }
  const std::byte* data() const { return borrowed() ? borrowed_ : owned_.data(); }
  std::size_t size() const { return borrowed() ? borrowed_size_ : owned_.size(); }
  bool empty() const { return size() == 0; }
  std::byte* begin() { return data(); }
  std::byte* end() { return data() + size(); }
  const std::byte* begin() const { return data(); }
  const std::byte* end() const { return data() + size(); }
  std::byte& operator[](std::size_t i) { return data()[i]; }
  const std::byte& operator[](std::size_t i) const { return data()[i]; }

  // Equal bytes, however each is held.
  friend bool operator==(const VoxelStorage& a, const VoxelStorage& b) {
    return a.size() == b.size() && std::equal(a.begin(), a.end(), b.begin());
  }

  void resize(std::size_t size) {
    own();
    owned_.resize(size);
  }
  void assign(std::size_t size, std::byte value) { *this = std::vector<std::byte>(size, value); }
  template <typename It>
  void assign(It first, It last) {
    *this = std::vector<std::byte>(first, last);
  }

 private:
  void own() {
    if (borrowed()) *this = std::vector<std::byte>(begin(), end());
  }

  std::vector<std::byte> owned_;
  std::byte* borrowed_ = nullptr;
  std::size_t borrowed_size_ = 0;
  std::shared_ptr<const void> owner_;
};

struct Volume {
  std::array<std::int64_t, 3> dims{0, 0, 0};
  ScalarType type = ScalarType::u8;
  glm::dvec3 spacing{1.0};
  glm::dvec3 origin{0.0};
  // Columns are the world directions of the index axes i, j, k (unit length).
  glm::dmat3 direction{1.0};
  VoxelStorage data;            // dims[0]*dims[1]*dims[2] voxels of `type`, i fastest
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
