// Compiled once per SIMD target by Highway's foreach_target.h; see cell_mask.h.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "cpu/cell_mask.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <algorithm>
#include <bit>
#include <cmath>
#include <cstring>
#include <limits>
#include <type_traits>

#include <tbb/blocked_range.h>
#include <tbb/task_arena.h>

#include <hwy/highway.h>

#include "cpu/cell_mask.h"
#include "cpu/parallel.h"

HWY_BEFORE_NAMESPACE();
namespace voxray {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// The geometry of one build: the voxels, their strides, and the interval [low, high] in the
// voxel type.
template <typename T>
struct CellRanges {
  const T* voxels;
  std::int64_t nx, ny, nz, plane, count;
  T low, high;

  // The cell at (x, y, z) on its own, with its upper corners clamped to the volume (the
  // border cells).
  bool Shows(std::int64_t x, std::int64_t y, std::int64_t z) const {
    const std::int64_t i = (z * ny + y) * nx + x;
    const std::int64_t ox = x + 1 < nx ? 1 : 0, oy = y + 1 < ny ? nx : 0, oz = z + 1 < nz ? plane : 0;
    T lo = voxels[i], hi = lo;
    for (std::int64_t c : {ox, oy, ox + oy, oz, oz + ox, oz + oy, oz + ox + oy}) {
      lo = std::min(lo, voxels[i + c]);
      hi = std::max(hi, voxels[i + c]);
    }
    return lo <= high && hi >= low;
  }
};

// Bits [begin, end) of the mask (begin a multiple of 8; end too, or the voxel count). Inner
// cells a vector at a time (64 for 8-bit voxels on AVX-512), their eight corners as eight
// unaligned loads (the corners of consecutive cells are consecutive voxels); then the cells whose upper corners clamp (x =
// nx - 1, y = ny - 1, z = nz - 1), which the vectors got wrong, and the rest, one at a time.
template <typename T>
void MaskBitsOf(const CellRanges<T>& r, std::int64_t begin, std::int64_t end, std::uint8_t* HWY_RESTRICT bits) {
  const hn::ScalableTag<T> d;
  const std::int64_t lanes = std::int64_t(hn::Lanes(d));
  const std::int64_t nx = r.nx, ny = r.ny, plane = r.plane;
  auto setBit = [&](std::int64_t i, bool on) {
    const std::uint8_t bit = std::uint8_t(1u << (i & 7));
    bits[i >> 3] = on ? std::uint8_t(bits[i >> 3] | bit) : std::uint8_t(bits[i >> 3] & ~bit);
  };
  // Voxel i's coordinates, from one division at the start of a stretch; then stepped along.
  struct Coordinates {
    std::int64_t x, y, z;
  };
  auto coordinates = [&](std::int64_t i) { return Coordinates{i % nx, (i / nx) % ny, i / plane}; };
  auto advance = [&](Coordinates& c) {
    if (++c.x < nx) return;
    c.x = 0;
    if (++c.y < ny) return;
    c.y = 0, ++c.z;
  };
  // Vectors whose every corner lies inside the volume (the last one at + plane + nx + 1).
  const std::int64_t vector_end = std::min(end, r.count - (plane + nx + 1));
  std::int64_t i = begin;
  if (lanes >= 8) {  // StoreMaskBits writes whole bytes
    const auto low = hn::Set(d, r.low), high = hn::Set(d, r.high);
    for (; i + lanes <= vector_end; i += lanes) {
      const T* p = r.voxels + i;
      auto lo = hn::Min(hn::LoadU(d, p), hn::LoadU(d, p + 1)), hi = hn::Max(hn::LoadU(d, p), hn::LoadU(d, p + 1));
      for (std::int64_t offset : {nx, plane, plane + nx}) {
        const auto a = hn::LoadU(d, p + offset), b = hn::LoadU(d, p + offset + 1);
        lo = hn::Min(lo, hn::Min(a, b));
        hi = hn::Max(hi, hn::Max(a, b));
      }
      // StoreMaskBits may write 8 bytes, more than a vector's lanes / 8 near a piece's end
      // (another thread's bytes): it writes a local word, and only the vector's bytes go out.
      std::uint64_t word = 0;
      hn::StoreMaskBits(d, hn::Not(hn::Or(hn::Gt(lo, high), hn::Lt(hi, low))), reinterpret_cast<std::uint8_t*>(&word));
      std::memcpy(bits + (i >> 3), &word, std::size_t(lanes / 8));
    }
    // The border cells among [begin, i), which the vectors got wrong: the last of every row,
    // and every cell of a plane's last row (the last plane lies past vector_end).
    if (begin < i) {
      Coordinates row = coordinates(begin / nx * nx);
      for (std::int64_t start = row.y * nx + row.z * plane; start < i; start += nx) {
        if (start + nx - 1 >= begin && start + nx - 1 < i) setBit(start + nx - 1, r.Shows(nx - 1, row.y, row.z));
        if (row.y == ny - 1)
          for (std::int64_t x = std::max<std::int64_t>(0, begin - start); x < nx - 1 && start + x < i; ++x)
            setBit(start + x, r.Shows(x, row.y, row.z));
        if (++row.y == ny) row.y = 0, ++row.z;
      }
    }
  }
  for (Coordinates c = coordinates(i); i < end; ++i, advance(c)) setBit(i, r.Shows(c.x, c.y, c.z));
}

template <typename T>
void MaskBits(const void* voxels, const std::int64_t* dims, double lo, double hi, std::int64_t begin, std::int64_t end,
              std::uint8_t* bits) {
  CellRanges<T> r;
  r.voxels = static_cast<const T*>(voxels);
  r.nx = dims[0], r.ny = dims[1], r.nz = dims[2], r.plane = r.nx * r.ny, r.count = r.plane * r.nz;
  // The interval in the voxel type (cellMask has left out one that misses the type's range).
  constexpr double kLowest = double(std::numeric_limits<T>::lowest()), kHighest = double(std::numeric_limits<T>::max());
  r.low = T(std::ceil(std::max(lo, kLowest)));
  r.high = T(std::floor(std::min(hi, kHighest)));
  MaskBitsOf(r, begin, end, bits);
}
void MaskBitsU8(const void* v, const std::int64_t* dims, double lo, double hi, std::int64_t begin, std::int64_t end,
                std::uint8_t* bits) {
  MaskBits<std::uint8_t>(v, dims, lo, hi, begin, end, bits);
}
void MaskBitsU16(const void* v, const std::int64_t* dims, double lo, double hi, std::int64_t begin, std::int64_t end,
                 std::uint8_t* bits) {
  MaskBits<std::uint16_t>(v, dims, lo, hi, begin, end, bits);
}
void MaskBitsI16(const void* v, const std::int64_t* dims, double lo, double hi, std::int64_t begin, std::int64_t end,
                 std::uint8_t* bits) {
  MaskBits<std::int16_t>(v, dims, lo, hi, begin, end, bits);
}

}  // namespace HWY_NAMESPACE
}  // namespace voxray
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace voxray {

HWY_EXPORT(MaskBitsU8);
HWY_EXPORT(MaskBitsU16);
HWY_EXPORT(MaskBitsI16);

bool cellMaskSupports(const Volume& volume) {
  const bool integer = volume.type == ScalarType::u8 || volume.type == ScalarType::u16 || volume.type == ScalarType::i16;
  // The kernel gathers 32-bit words at byte offset voxel / 8, from voxel indices it keeps in
  // 32 bits.
  return integer && volume.voxelCount() > 0 && volume.voxelCount() < (std::int64_t(1) << 31);
}

CellMask cellMask(const Volume& volume, double lo, double hi, int threads) {
  CellMask mask;
  if (!cellMaskSupports(volume)) return mask;
  const std::int64_t count = volume.voxelCount();
  mask.byte_count = std::size_t((count + 7) / 8) + 4;
  mask.bytes.reset(new std::uint8_t[mask.byte_count]);  // every byte is written below
  std::fill_n(mask.bytes.get() + mask.byte_count - 4, 4, std::uint8_t(0));
  if (count % 8) mask.bytes[count / 8] = 0;  // the bits past the last voxel
  // No value of the voxel type lies in [lo, hi]: no cell meets it.
  const glm::dvec2 type_range = visitScalarType(volume.type, [](auto tag) {
    using T = decltype(tag);
    return glm::dvec2(double(std::numeric_limits<T>::lowest()), double(std::numeric_limits<T>::max()));
  });
  if (!(lo <= hi) || lo > type_range.y || hi < type_range.x) {
    std::fill_n(mask.bytes.get(), mask.byte_count, std::uint8_t(0));
    return mask;
  }
  auto bits = volume.type == ScalarType::u8    ? HWY_DYNAMIC_DISPATCH(MaskBitsU8)
              : volume.type == ScalarType::u16 ? HWY_DYNAMIC_DISPATCH(MaskBitsU16)
                                               : HWY_DYNAMIC_DISPATCH(MaskBitsI16);
  // In pieces of whole bytes, on the caller's threads (parallelFor, as the renderer's tiles, so
  // that ThreadSanitizer builds check the pieces' writes).
  constexpr std::int64_t kPiece = 1 << 16;  // voxels, a multiple of 8
  tbb::task_arena arena(workerCount(threads));
  parallelFor(arena, tbb::blocked_range<std::int64_t>(0, (count + kPiece - 1) / kPiece),
              [&](const tbb::blocked_range<std::int64_t>& pieces) {
                for (std::int64_t p = pieces.begin(); p < pieces.end(); ++p)
                  bits(volume.data.data(), volume.dims.data(), lo, hi, p * kPiece, std::min(count, (p + 1) * kPiece),
                       mask.bytes.get());
              });
  for (std::size_t b = 0; b < mask.byte_count; b += 8) {  // the padding's bytes are zero
    std::uint64_t word = 0;
    std::memcpy(&word, mask.bytes.get() + b, std::min<std::size_t>(8, mask.byte_count - b));
    mask.cells += std::popcount(word);
  }
  return mask;
}

}  // namespace voxray
#endif  // HWY_ONCE
