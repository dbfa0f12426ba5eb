// Compiled once per SIMD target by Highway's foreach_target.h; see simd_sampler.h.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "cpu/simd_sampler.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <algorithm>
#include <cstring>
#include <limits>
#include <optional>
#include <type_traits>

#include <tbb/blocked_range.h>
#include <tbb/task_arena.h>

#include <hwy/highway.h>
#include <hwy/contrib/math/math-inl.h>

#include "core/error.h"
#include "core/memory_budget.h"
#include "cpu/parallel.h"
#include "cpu/simd_sampler.h"

HWY_BEFORE_NAMESPACE();
namespace voxray {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// float -> int32 by truncation, for values that fit in int32 (the kernels' clamped positions and
// table coordinates; NaN cannot reach them). hn::ConvertTo also makes values past the int32
// range saturate, which on x86 costs four more instructions a vector after vcvttps2dq (12 of
// the ~50 in the cell mask's test loop, three conversions a vector); the conversion alone gives
// the same numbers for these values: images byte-identical, chest composite 0.948 of the time
// (docs/RENDERING.md).
template <class DI, class VF>
HWY_INLINE hn::Vec<DI> TruncateInRange(DI di, VF v) {
#if HWY_ARCH_X86 && HWY_TARGET != HWY_SCALAR && HWY_TARGET != HWY_EMU128
  if constexpr (sizeof(v.raw) == 16) {
    return hn::Vec<DI>{_mm_cvttps_epi32(v.raw)};
  }
#if HWY_TARGET <= HWY_AVX2
  if constexpr (sizeof(v.raw) == 32) {
    return hn::Vec<DI>{_mm256_cvttps_epi32(v.raw)};
  }
#endif
#if HWY_TARGET <= HWY_AVX3
  if constexpr (sizeof(v.raw) == 64) {
    // (the zero-masked form with every lane: GCC 12 warns of the plain form's undefined
    // pass-through operand once it is inlined)
    return hn::Vec<DI>{_mm512_maskz_cvttps_epi32(__mmask16(0xFFFF), v.raw)};
  }
#endif
#endif
  return hn::ConvertTo(di, v);
}

// A vector's byte offsets, one a lane, kept in memory for reads by plain loads, which then take
// each lane's offset with one load. (Left to itself GCC moves each lane out of the vector
// register again for every read where the reads are inlined: an extract and a sign extension a
// lane, and moves to spare vector registers when it runs out of general ones. The empty asm
// hides the stored values from it.)
template <class DI>
struct LaneOffsets {
  alignas(64) int32_t at[hn::MaxLanes(DI())];
  LaneOffsets() = default;  // unset
  LaneOffsets(DI di, hn::Vec<DI> offset) { Set(di, offset); }
  void Set(DI di, hn::Vec<DI> offset) {
    hn::Store(offset, di, at);
    asm("" : "+m"(at));
  }
};

// The words at byte offsets o.at + delta from `base`, sizeof(Word) bytes a lane, by one plain
// load a lane into `words`. On the AMD EPYC of docs/RENDERING.md a 16-lane gather is microcoded
// and takes longer than 16 loads, 16 stores and a vector load.
template <class Word, class DI>
HWY_INLINE void LoadLanesPlainly(DI di, const int32_t* base, std::intptr_t delta, const LaneOffsets<DI>& o,
                                 Word* HWY_RESTRICT words) {
  // The bytes from `delta` on, as an address: o.at + delta lies inside the data, but delta alone
  // may point before it.
  const auto* from = reinterpret_cast<const std::uint8_t*>(reinterpret_cast<std::uintptr_t>(base) + delta);
  for (size_t lane = 0; lane < hn::Lanes(di); ++lane) std::memcpy(&words[lane], from + o.at[lane], sizeof(Word));
}
// The 32-bit words at byte offsets o.at + delta from `base`, as GatherOffset reads them, by plain loads.
template <class DI>
HWY_INLINE hn::Vec<DI> LoadWordsPlainly(DI di, const int32_t* base, std::intptr_t delta, const LaneOffsets<DI>& o) {
  alignas(64) int32_t words[hn::MaxLanes(DI())];
  LoadLanesPlainly(di, base, delta, o, words);
  return hn::Load(di, words);
}

// The 32-bit words at byte offsets `offset` and `offset` + 4 from `base`, per lane, by 64-bit
// gathers (one for each half of the lanes). A gather's cost goes by the lanes it loads (on the
// AMD EPYC of docs/RENDERING.md a 16-lane 32-bit gather from L1 takes 8.5 ns, an 8-lane 64-bit
// one 5.4 ns), so two adjacent words cost two thirds of what two 32-bit gathers do.
// WordPairsPlainly: the same words at o.at + delta and o.at + delta + 4, by plain 8-byte loads.
#if HWY_TARGET == HWY_SCALAR
template <class DI>
HWY_INLINE void WordPairs(DI di, const int32_t* base, hn::Vec<DI> offset, hn::Vec<DI>& first, hn::Vec<DI>& second) {
  first = hn::GatherOffset(di, base, offset);
  second = hn::GatherOffset(di, base, hn::Add(offset, hn::Set(di, 4)));
}
template <class DI>
HWY_INLINE void WordPairsPlainly(DI di, const int32_t* base, std::intptr_t delta, const LaneOffsets<DI>& o,
                                 hn::Vec<DI>& first, hn::Vec<DI>& second) {
  first = LoadWordsPlainly(di, base, delta, o);
  second = LoadWordsPlainly(di, base, delta + 4, o);
}
#else
// The low and the high words of the 64-bit pairs of the lower and the upper half of the lanes,
// in lane order.
template <class DI>
HWY_INLINE void SplitWordPairs(DI di, hn::Vec<DI> lower, hn::Vec<DI> upper, hn::Vec<DI>& first, hn::Vec<DI>& second) {
  first = hn::ConcatEven(di, upper, lower);
  second = hn::ConcatOdd(di, upper, lower);
}
template <class DI>
HWY_INLINE void WordPairs(DI di, const int32_t* base, hn::Vec<DI> offset, hn::Vec<DI>& first, hn::Vec<DI>& second) {
  const hn::Repartition<int64_t, DI> d64;
  const hn::Half<DI> dh;
  const auto* words = reinterpret_cast<const int64_t*>(base);
  SplitWordPairs(di, hn::BitCast(di, hn::GatherOffset(d64, words, hn::PromoteTo(d64, hn::LowerHalf(dh, offset)))),
                 hn::BitCast(di, hn::GatherOffset(d64, words, hn::PromoteTo(d64, hn::UpperHalf(dh, offset)))), first, second);
}
template <class DI>
HWY_INLINE void WordPairsPlainly(DI di, const int32_t* base, std::intptr_t delta, const LaneOffsets<DI>& o,
                                 hn::Vec<DI>& first, hn::Vec<DI>& second) {
  const hn::Repartition<int64_t, DI> d64;
  alignas(64) int64_t pairs[hn::MaxLanes(DI())];
  LoadLanesPlainly(di, base, delta, o, pairs);
  SplitWordPairs(di, hn::BitCast(di, hn::Load(d64, pairs)), hn::BitCast(di, hn::Load(d64, pairs + hn::Lanes(d64))), first, second);
}
#endif

// The TF's entries `cell` and `cell` + 1 of all four channels per lane, from the table entry by
// entry (RGBA), by one 32-byte load a lane and an 8 x 8 transpose in each half of the lanes:
// 16 loads and 24 shuffles where the channel-major table takes eight 8-lane 64-bit gathers.
// 16-lane (AVX-512) targets only; entries[c] is channel c of entry `cell`, entries[4 + c] of
// `cell` + 1.
#if HWY_TARGET <= HWY_AVX3
inline constexpr bool kTfByEntry = true;
// GCC 12 takes the intrinsics' undefined pass-through operands (_mm512_undefined_ps) for
// uninitialised values once they are inlined here.
HWY_DIAGNOSTICS(push)
HWY_DIAGNOSTICS_OFF(disable : 4701, ignored "-Wmaybe-uninitialized")
template <class DF>
HWY_INLINE void TfEntriesPlainly(DF, const float* rgba, hn::Vec<hn::RebindToSigned<DF>> cell, hn::Vec<DF> entries[8]) {
  static_assert(hn::MaxLanes(DF()) == 16, "an AVX-512 vector of floats");
  const hn::RebindToSigned<DF> di;
  const LaneOffsets<decltype(di)> entry(di, hn::ShiftLeft<4>(cell));  // the entries' byte offsets
  const auto* bytes = reinterpret_cast<const std::uint8_t*>(rgba);
  auto entryPair = [&](int l) HWY_ATTR { return _mm256_loadu_ps(reinterpret_cast<const float*>(bytes + entry.at[l])); };
  __m512 row[8];  // row l: lane l's two entries in the low half, lane l + 8's in the high half
  for (int l = 0; l < 8; ++l)
    row[l] = _mm512_insertf32x8(_mm512_zextps256_ps512(entryPair(l)), entryPair(l + 8), 1);
  __m512 pairs[8], quads[8];
  for (int k = 0; k < 4; ++k) {
    pairs[2 * k] = _mm512_unpacklo_ps(row[2 * k], row[2 * k + 1]);
    pairs[2 * k + 1] = _mm512_unpackhi_ps(row[2 * k], row[2 * k + 1]);
  }
  for (int k = 0; k < 2; ++k) {  // quads[4k + c]: element c (low 128 bits) and c + 4 of rows 4k .. 4k + 3
    quads[4 * k + 0] = _mm512_shuffle_ps(pairs[4 * k + 0], pairs[4 * k + 2], 0x44);
    quads[4 * k + 1] = _mm512_shuffle_ps(pairs[4 * k + 0], pairs[4 * k + 2], 0xEE);
    quads[4 * k + 2] = _mm512_shuffle_ps(pairs[4 * k + 1], pairs[4 * k + 3], 0x44);
    quads[4 * k + 3] = _mm512_shuffle_ps(pairs[4 * k + 1], pairs[4 * k + 3], 0xEE);
  }
  const __m512i first = _mm512_setr_epi32(0, 1, 2, 3, 16, 17, 18, 19, 8, 9, 10, 11, 24, 25, 26, 27);
  const __m512i second = _mm512_setr_epi32(4, 5, 6, 7, 20, 21, 22, 23, 12, 13, 14, 15, 28, 29, 30, 31);
  for (int c = 0; c < 4; ++c) {
    entries[c] = hn::Vec<DF>{_mm512_permutex2var_ps(quads[c], first, quads[c + 4])};
    entries[4 + c] = hn::Vec<DF>{_mm512_permutex2var_ps(quads[c], second, quads[c + 4])};
  }
}
HWY_DIAGNOSTICS(pop)
#else
inline constexpr bool kTfByEntry = false;
template <class DF>
HWY_INLINE void TfEntriesPlainly(DF, const float*, hn::Vec<hn::RebindToSigned<DF>>, hn::Vec<DF>*) {}
#endif

// The volume as broadcast vectors, and its reads, for voxels of type kType (u8, u16, i16 or
// f32: a compile-time choice, so that no read branches on the type). Gathers have 32-bit
// lanes; 8- and 16-bit voxels come from 32-bit words that lie inside the data (shifted per
// lane), so no read ever leaves the volume. kMayLoadPlainly: whether this kernel may read the
// y-pair copy by plain loads where the volume asks for it (the isosurface kernels keep the
// gathers: see their callers); a compile-time choice, so that their loops carry no plain path.
template <class DF, ScalarType kType, bool kMayLoadPlainly = true>
struct Lattice {
  using VF = hn::Vec<DF>;
  using DI = hn::RebindToSigned<DF>;
  using DU = hn::RebindToUnsigned<DF>;
  using VI = hn::Vec<DI>;
  DF df;
  DI di;
  DU du;
  const SimdVolume& v;
  const int32_t* base;
  static constexpr int size = kType == ScalarType::u8 ? 1 : (kType == ScalarType::f32 ? 4 : 2);  // bytes per voxel
  bool pairs;     // dx = 1: both voxels of an x pair come from one 32-bit word (8/16-bit)
  bool rows;      // every axis has >= 4 voxels: the 12-row gradient can be used
  const int32_t* y_pair_base;  // 8-bit voxels: the y-pair copy (SimdVolume::y_pairs), or null
  bool y_pairs;
  bool plain_loads;  // the volume asks for the copy's words by plain loads (SimdVolume::plain_loads)
  bool LoadsPlainly() const { return kMayLoadPlainly && plain_loads; }  // and this kernel may
  VF max_x, max_y, max_z;
  VI lo_x, lo_y, lo_z, bytes, ox, oy, oz, last_word;  // ox, oy, oz: byte offsets of the upper neighbours

  explicit Lattice(const SimdVolume& volume)
      : v(volume),
        base(reinterpret_cast<const int32_t*>(volume.data)),
        pairs(volume.dx == 1 && size < 4),
        rows(volume.max[0] >= 3.0f && volume.max[1] >= 3.0f && volume.max[2] >= 3.0f),
        y_pair_base(reinterpret_cast<const int32_t*>(volume.y_pairs)),
        y_pairs(kType == ScalarType::u8 && volume.y_pairs != nullptr),
        plain_loads(y_pairs && volume.plain_loads),
        max_x(hn::Set(df, volume.max[0])), max_y(hn::Set(df, volume.max[1])), max_z(hn::Set(df, volume.max[2])),
        lo_x(hn::Set(di, volume.lower_max[0])), lo_y(hn::Set(di, volume.lower_max[1])), lo_z(hn::Set(di, volume.lower_max[2])),
        bytes(hn::Set(di, size)),
        ox(hn::Set(di, volume.dx * size)), oy(hn::Set(di, volume.dy * size)), oz(hn::Set(di, volume.dz * size)),
        last_word(hn::Set(di, int32_t(volume.bytes) - 4)) {}

  // Byte offset of voxel (ix, iy, iz): two multiplies side by side, the voxel size a shift.
  // oy and oz are the row and plane strides in bytes, or 0 on a one-voxel axis, where the
  // index is 0 too.
  VI ByteOffset(VI ix, VI iy, VI iz) const {
    return hn::Add(hn::ShiftLeft<size == 1 ? 0 : (size == 2 ? 1 : 2)>(ix), hn::Add(hn::Mul(iy, oy), hn::Mul(iz, oz)));
  }

  VF ToFloat(hn::Vec<DU> bits) const { return hn::ConvertTo(df, hn::BitCast(di, bits)); }
  // The low and high 16-bit halves of 32-bit words, signed or not as the voxel type.
  VF Low16(VI word) const {
    if constexpr (kType == ScalarType::i16) return hn::ConvertTo(df, hn::ShiftRight<16>(hn::ShiftLeft<16>(word)));
    return ToFloat(hn::And(hn::BitCast(du, word), hn::Set(du, 0xFFFFu)));
  }
  VF High16(VI word) const {
    if constexpr (kType == ScalarType::i16) return hn::ConvertTo(df, hn::ShiftRight<16>(word));
    return ToFloat(hn::ShiftRight<16>(hn::BitCast(du, word)));
  }

  // The 32-bit word that starts at byte `offset`, or near the end of the data the last
  // word, shifted down so that its low bytes are still the ones at `offset`.
  hn::Vec<DU> WordAt(VI offset) const {
    auto start = hn::Min(offset, last_word);
    auto shift = hn::BitCast(du, hn::ShiftLeft<3>(hn::Sub(offset, start)));
    return hn::BitCast(du, hn::GatherOffset(di, base, start)) >> shift;
  }
  // One voxel at byte offset `offset`.
  VF Fetch(VI offset) const {
    if constexpr (size == 4) return hn::BitCast(df, hn::GatherOffset(di, base, offset));  // float32
    auto word = WordAt(offset);
    if constexpr (size == 1) return ToFloat(hn::And(word, hn::Set(du, 0xFFu)));
    return Low16(hn::BitCast(di, word));
  }
  // The voxel at byte offset `offset` and its +x neighbour (which exists: a cell's lower
  // corner is at most n - 2): one word for 8- and 16-bit voxels.
  void FetchPair(VI offset, VF& first, VF& second) const {
    if (!pairs) {
      first = Fetch(offset);
      second = Fetch(hn::Add(offset, ox));
      return;
    }
    auto word = WordAt(offset);
    if constexpr (size == 1) {
      first = ToFloat(hn::And(word, hn::Set(du, 0xFFu)));
      second = ToFloat(hn::And(hn::ShiftRight<8>(word), hn::Set(du, 0xFFu)));
    } else {
      first = Low16(hn::BitCast(di, word));
      second = High16(hn::BitCast(di, word));
    }
  }
  // 8-bit voxels with the y-pair copy: reads at voxel offset corner + `delta` (delta a number of
  // voxels, the same for every lane), by gathers, or where LoadsPlainly() by plain loads from
  // `at`, the corners' byte offsets stored once per vector (SetCopyOffsets), so that each of a
  // vector's reads (the value's two words, the gradient's six) takes its lane's offset with one
  // load and adds a constant (paired rounds against extracting the offsets again for each read:
  // docs/RENDERING.md).
  using CopyOffsets = LaneOffsets<DI>;
  void SetCopyOffsets(CopyOffsets& at, VI corner) const {
    if (LoadsPlainly()) at.Set(di, hn::ShiftLeft<1>(corner));
  }
  // The word that holds voxels (x, y), (x, y + 1), (x + 1, y), (x + 1, y + 1) of its plane in
  // bytes 0-3, and one of them.
  hn::Vec<DU> CopyWord(VI corner, const CopyOffsets& at, int32_t delta) const {
    if (LoadsPlainly()) return hn::BitCast(du, LoadWordsPlainly(di, y_pair_base, std::intptr_t(2) * delta, at));
    return hn::BitCast(du, hn::GatherOffset(di, y_pair_base, hn::ShiftLeft<1>(hn::Add(corner, hn::Set(di, delta)))));
  }
  // The words at corner + delta and corner + delta + 2 (adjacent in the copy), together: one
  // 8-byte read a lane.
  void CopyWordsTwoApart(VI corner, const CopyOffsets& at, int32_t delta, hn::Vec<DU>& first, hn::Vec<DU>& second) const {
    VI a, b;
    if (LoadsPlainly()) {
      WordPairsPlainly(di, y_pair_base, std::intptr_t(2) * delta, at, a, b);
    } else {
      WordPairs(di, y_pair_base, hn::ShiftLeft<1>(hn::Add(corner, hn::Set(di, delta))), a, b);
    }
    first = hn::BitCast(du, a), second = hn::BitCast(du, b);
  }
  // Byte `byte` of each word by one byte shuffle (the other three bytes zero) rather than a
  // shift and a mask. The shuffle indexes bytes within each 128-bit block, where 32-bit lane q
  // starts at byte 4q; an index with its top bit set gives 0.
  VF PairByte(hn::Vec<DU> word, int byte) const {
    alignas(16) static constexpr uint32_t kByteOfWord[4][4] = {
        {0x80808000u, 0x80808004u, 0x80808008u, 0x8080800Cu}, {0x80808001u, 0x80808005u, 0x80808009u, 0x8080800Du},
        {0x80808002u, 0x80808006u, 0x8080800Au, 0x8080800Eu}, {0x80808003u, 0x80808007u, 0x8080800Bu, 0x8080800Fu}};
    return ToFloat(hn::TableLookupBytesOr0(word, hn::LoadDup128(du, kByteOfWord[byte])));
  }
  // The x pair (x, x + 1) of row y (y_row 0) or y + 1 (y_row 1) from a pair word, lerped at fx.
  VF PairRow(hn::Vec<DU> word, int y_row, VF fx) const { return Lerp(PairByte(word, y_row), PairByte(word, 2 + y_row), fx); }

  // Voxels x-1 .. x+2 of a row, `offset` the byte offset of x-1 (the caller keeps x-1 and
  // x+2 inside the row).
  void FetchRow4(VI offset, VF a[4]) const {
    if constexpr (size == 1) {
      auto word = hn::BitCast(du, hn::GatherOffset(di, base, offset));
      const auto byte = hn::Set(du, 0xFFu);
      a[0] = ToFloat(hn::And(word, byte));
      a[1] = ToFloat(hn::And(hn::ShiftRight<8>(word), byte));
      a[2] = ToFloat(hn::And(hn::ShiftRight<16>(word), byte));
      a[3] = ToFloat(hn::ShiftRight<24>(word));
    } else if constexpr (size == 2) {
      auto w0 = hn::GatherOffset(di, base, offset), w1 = hn::GatherOffset(di, base, hn::Add(offset, hn::Set(di, 4)));
      a[0] = Low16(w0), a[1] = High16(w0), a[2] = Low16(w1), a[3] = High16(w1);
    } else {
      for (int c = 0; c < 4; ++c)
        a[c] = hn::BitCast(df, hn::GatherOffset(di, base, hn::Add(offset, hn::Set(di, 4 * c))));
    }
  }

  // The cell that holds index-space positions clamped to the voxel centres, and the
  // positions within it, as VoxelSampler::trilinear finds them.
  struct Cell {
    VI b;       // byte offset of its lower corner (at most n - 2 on an axis of two or more voxels)
    VF fx, fy, fz;
  };
  HWY_INLINE Cell CellAt(VF px, VF py, VF pz) const {
    const auto zero = hn::Zero(df);
    px = hn::Min(hn::Max(px, zero), max_x);
    py = hn::Min(hn::Max(py, zero), max_y);
    pz = hn::Min(hn::Max(pz, zero), max_z);
    const auto ix = hn::Min(TruncateInRange(di, px), lo_x), iy = hn::Min(TruncateInRange(di, py), lo_y),
               iz = hn::Min(TruncateInRange(di, pz), lo_z);
    Cell c;
    c.b = ByteOffset(ix, iy, iz);
    c.fx = hn::Sub(px, hn::ConvertTo(df, ix)), c.fy = hn::Sub(py, hn::ConvertTo(df, iy)), c.fz = hn::Sub(pz, hn::ConvertTo(df, iz));
    return c;
  }
  // The lanes whose cell has its bit set in a CellMask: bit (i & 7) of byte i / 8, i the index
  // of the cell's lower corner.
  hn::Mask<DF> InCellMask(const std::uint8_t* mask, const Cell& c) const {
    const auto voxel = hn::ShiftRight<size == 1 ? 0 : (size == 2 ? 1 : 2)>(c.b);
    auto word = hn::BitCast(du, hn::GatherOffset(di, reinterpret_cast<const int32_t*>(mask), hn::ShiftRight<3>(voxel)));
    auto bit = hn::And(word >> hn::BitCast(du, hn::And(voxel, hn::Set(di, 7))), hn::Set(du, 1u));
    return hn::RebindMask(df, hn::Ne(bit, hn::Zero(du)));
  }
  // Trilinear value at index-space positions, clamped to the voxel centres: the same
  // arithmetic, in the same order, as VoxelSampler::trilinear.
  HWY_INLINE VF Trilinear(VF px, VF py, VF pz) const { return Trilinear(CellAt(px, py, pz)); }
  HWY_INLINE VF Trilinear(const Cell& cell) const {
    const auto fx = cell.fx, fy = cell.fy, fz = cell.fz;
    const auto b = cell.b;
    if (y_pairs) {  // the cell's two faces, one word each
      CopyOffsets at;
      SetCopyOffsets(at, b);
      const auto face0 = CopyWord(b, at, 0), face1 = CopyWord(b, at, v.dz);
      return Lerp(Lerp(PairRow(face0, 0, fx), PairRow(face0, 1, fx), fy), Lerp(PairRow(face1, 0, fx), PairRow(face1, 1, fx), fy), fz);
    }
    VF a, c;
    FetchPair(b, a, c);
    auto c00 = Lerp(a, c, fx);
    FetchPair(hn::Add(b, oy), a, c);
    auto c10 = Lerp(a, c, fx);
    FetchPair(hn::Add(b, oz), a, c);
    auto c01 = Lerp(a, c, fx);
    FetchPair(hn::Add(b, hn::Add(oz, oy)), a, c);
    auto c11 = Lerp(a, c, fx);
    return Lerp(Lerp(c00, c10, fy), Lerp(c01, c11, fy), fz);
  }

  // Central differences f(p + e_a) - f(p - e_a) (h = 1) for positions whose cell and its
  // neighbours lie inside the volume (1 <= p < n - 2 on every axis; other lanes give
  // unused numbers from reads that stay inside). Trilinear interpolation is linear and
  // shift-invariant, so this is the trilinear interpolation of the voxels' own central
  // differences: 12 rows of voxels instead of 6 x 8 single voxels. In two parts: the cell's
  // own four rows (x-1 .. x+2), which also give the trilinear value, then the eight rows
  // beside them in y and z. With the y-pair copy the first part also reads the four beside
  // them in y (the same 8-byte reads hold them), so the second reads only the two words of
  // planes z - 1 and z + 2: six reads a lane in all instead of eight.
  struct CellRows {
    VI b;                      // byte offset of voxel (i, j, k)
    VF fx, fy, fz;             // the position within the cell
    VF r[2][2], gx[2][2];      // [y][z]: values along x at fx, and the x differences
    // With the y-pair copy, rows y - 1 and y + 2 of both planes (at fx), read with the cell's rows.
    VF y_before[2], y_after[2];
    CopyOffsets copy;  // with the y-pair copy: its reads' offsets of voxel (i, j, k) (SetCopyOffsets)
  };
  CellRows FetchCellRows(VF px, VF py, VF pz) const {
    const auto one = hn::Set(df, 1.0f);
    auto cx = hn::Min(hn::Max(px, one), hn::Sub(max_x, hn::Set(df, 2.0f)));
    auto cy = hn::Min(hn::Max(py, one), hn::Sub(max_y, hn::Set(df, 2.0f)));
    auto cz = hn::Min(hn::Max(pz, one), hn::Sub(max_z, hn::Set(df, 2.0f)));
    auto ix = TruncateInRange(di, cx), iy = TruncateInRange(di, cy), iz = TruncateInRange(di, cz);
    CellRows cell;
    cell.fx = hn::Sub(px, hn::ConvertTo(df, ix)), cell.fy = hn::Sub(py, hn::ConvertTo(df, iy)),
    cell.fz = hn::Sub(pz, hn::ConvertTo(df, iz));
    cell.b = ByteOffset(ix, iy, iz);
    const auto y1 = oy, z1 = oz;  // every axis has >= 4 voxels here
    // Row (y, z) from its voxels x-1 .. x+2: the value along x at fx, and the x difference.
    auto keepRow = [&](int y, int z, const VF a[4]) HWY_ATTR {
      cell.r[y][z] = Lerp(a[1], a[2], cell.fx);
      cell.gx[y][z] = Lerp(hn::Sub(a[2], a[0]), hn::Sub(a[3], a[1]), cell.fx);
    };
    VF a[4];
    if (y_pairs) SetCopyOffsets(cell.copy, cell.b);
    for (int z = 0; z < 2; ++z) {
      if (y_pairs) {
        // x-1 .. x+2 of rows y - 1 and y (two words from (x-1, y-1)), and of rows y + 1 and y + 2
        // (two words from (x-1, y+1)): the cell's two rows and the ones beside them in y.
        hn::Vec<DU> below_left, below_right, above_left, above_right;
        const int32_t corner = (z ? v.dz : 0) - 1;  // (x - 1, y) of the plane, from the cell's (i, j, k)
        CopyWordsTwoApart(cell.b, cell.copy, corner - v.dy, below_left, below_right);
        CopyWordsTwoApart(cell.b, cell.copy, corner + v.dy, above_left, above_right);
        a[0] = PairByte(below_left, 1), a[1] = PairByte(below_left, 3), a[2] = PairByte(below_right, 1), a[3] = PairByte(below_right, 3);
        keepRow(0, z, a);
        a[0] = PairByte(above_left, 0), a[1] = PairByte(above_left, 2), a[2] = PairByte(above_right, 0), a[3] = PairByte(above_right, 2);
        keepRow(1, z, a);
        cell.y_before[z] = Lerp(PairByte(below_left, 2), PairByte(below_right, 0), cell.fx);
        cell.y_after[z] = Lerp(PairByte(above_left, 3), PairByte(above_right, 1), cell.fx);
      } else {
        const auto plane = z ? hn::Add(cell.b, z1) : cell.b;
        for (int y = 0; y < 2; ++y) {
          FetchRow4(hn::Sub(y ? hn::Add(plane, y1) : plane, bytes), a);
          keepRow(y, z, a);
        }
      }
    }
    return cell;
  }
  // The trilinear value from the cell's rows: for interior lanes, the same numbers as
  // Trilinear (the same corners, lerped in the same order).
  static VF CellValue(const CellRows& c) {
    return Lerp(Lerp(c.r[0][0], c.r[1][0], c.fy), Lerp(c.r[0][1], c.r[1][1], c.fy), c.fz);
  }
  void CellDifferences(const CellRows& c, VF& dx, VF& dy, VF& dz) const {
    const auto y1 = oy, z1 = oz;  // every axis has >= 4 voxels here
    auto rowValue = [&](VI row) {
      VF first, second;
      FetchPair(row, first, second);
      return Lerp(first, second, c.fx);
    };
    const auto y2 = hn::Add(y1, y1), z2 = hn::Add(z1, z1);
    VF y_before[2], y_after[2], z_before[2], z_after[2];
    if (y_pairs) {  // rows y - 1 and y + 2 came with the cell's rows; both rows of planes z - 1 and z + 2 in one word
      for (int z = 0; z < 2; ++z) y_before[z] = c.y_before[z], y_after[z] = c.y_after[z];
      const auto below = CopyWord(c.b, c.copy, -v.dz), above = CopyWord(c.b, c.copy, 2 * v.dz);
      for (int y = 0; y < 2; ++y) z_before[y] = PairRow(below, y, c.fx), z_after[y] = PairRow(above, y, c.fx);
    } else {
      for (int z = 0; z < 2; ++z) {
        auto plane = z ? hn::Add(c.b, z1) : c.b;
        y_before[z] = rowValue(hn::Sub(plane, y1));
        y_after[z] = rowValue(hn::Add(plane, y2));
      }
      for (int y = 0; y < 2; ++y) {
        auto line = y ? hn::Add(c.b, y1) : c.b;
        z_before[y] = rowValue(hn::Sub(line, z1));
        z_after[y] = rowValue(hn::Add(line, z2));
      }
    }
    const auto fy = c.fy, fz = c.fz;
    dx = Lerp(Lerp(c.gx[0][0], c.gx[1][0], fy), Lerp(c.gx[0][1], c.gx[1][1], fy), fz);
    dy = Lerp(Lerp(hn::Sub(c.r[1][0], y_before[0]), hn::Sub(y_after[0], c.r[0][0]), fy),
              Lerp(hn::Sub(c.r[1][1], y_before[1]), hn::Sub(y_after[1], c.r[0][1]), fy), fz);
    dz = Lerp(Lerp(hn::Sub(c.r[0][1], z_before[0]), hn::Sub(z_after[0], c.r[0][0]), fz),
              Lerp(hn::Sub(c.r[1][1], z_before[1]), hn::Sub(z_after[1], c.r[1][0]), fz), fy);
  }
  void RowDifferences(VF px, VF py, VF pz, VF& dx, VF& dy, VF& dz) const {
    CellDifferences(FetchCellRows(px, py, pz), dx, dy, dz);
  }
  // Lanes for which RowDifferences holds.
  hn::Mask<DF> RowInterior(VF px, VF py, VF pz) const {
    const auto one = hn::Set(df, 1.0f);
    auto in_x = hn::And(hn::Ge(px, one), hn::Lt(px, hn::Sub(max_x, one)));
    auto in_y = hn::And(hn::Ge(py, one), hn::Lt(py, hn::Sub(max_y, one)));
    auto in_z = hn::And(hn::Ge(pz, one), hn::Lt(pz, hn::Sub(max_z, one)));
    return hn::And(in_x, hn::And(in_y, in_z));
  }

  static VF Lerp(VF a, VF b, VF t) { return hn::Add(a, hn::Mul(hn::Sub(b, a), t)); }  // as the scalar lerp
};

// Sample positions t_i = t0 + (first + i + j) * step along the ray, for lanes i.
template <class DF>
struct RaySamples {
  using VF = hn::Vec<DF>;
  VF o_x, o_y, o_z, d_x, d_y, d_z, t0, j, step;
  RaySamples(DF df, const float* origin, const float* direction, float t0_, float j_, float step_)
      : o_x(hn::Set(df, origin[0])), o_y(hn::Set(df, origin[1])), o_z(hn::Set(df, origin[2])),
        d_x(hn::Set(df, direction[0])), d_y(hn::Set(df, direction[1])), d_z(hn::Set(df, direction[2])),
        t0(hn::Set(df, t0_)), j(hn::Set(df, j_)), step(hn::Set(df, step_)) {}
  VF T(DF df, int first) const {
    const hn::RebindToSigned<DF> di;
    return At(df, hn::Add(hn::Iota(di, 0), hn::Set(di, first)));
  }
  // t at the lanes' sample indices k
  VF At(DF df, hn::Vec<hn::RebindToSigned<DF>> k) const { return hn::Add(t0, hn::Mul(hn::Add(hn::ConvertTo(df, k), j), step)); }
  // origin + t * direction, unfused as in the scalar code
  VF X(VF t) const { return hn::Add(o_x, hn::Mul(t, d_x)); }
  VF Y(VF t) const { return hn::Add(o_y, hn::Mul(t, d_y)); }
  VF Z(VF t) const { return hn::Add(o_z, hn::Mul(t, d_z)); }
};

template <ScalarType kType>
void SampleRunOf(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
                 int first, int count, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> df;
  const int lanes = int(hn::Lanes(df));
  const Lattice<decltype(df), kType> lattice(v);
  const RaySamples<decltype(df)> ray(df, origin, direction, t0, j, step);
  alignas(64) float buffer[kSimdRunMax + 16];
  for (int i = 0; i < count; i += lanes) {
    auto t = ray.T(df, first + i);
    auto value = lattice.Trilinear(ray.X(t), ray.Y(t), ray.Z(t));
    hn::Store(value, df, buffer + i);
  }
  for (int i = 0; i < count; ++i) out[i] = buffer[i];
}

template <ScalarType kType>
void BisectCrossingsOf(const SimdVolume& v, const RayBatch& rays, int count, const float* HWY_RESTRICT t_below,
                       const float* HWY_RESTRICT t_above, float iso, int steps, float* HWY_RESTRICT t_hit) {
  const hn::ScalableTag<float> df;
  const int lanes = int(hn::Lanes(df));
  const Lattice<decltype(df), kType, false> lattice(v);  // gathers, as the search (FirstAtOrAboveOf)
  const auto half = hn::Set(df, 0.5f), level = hn::Set(df, iso);
  for (int i = 0; i < count; i += lanes) {
    const auto ox = hn::LoadU(df, rays.origin_x + i), oy = hn::LoadU(df, rays.origin_y + i), oz = hn::LoadU(df, rays.origin_z + i);
    const auto dx = hn::LoadU(df, rays.direction_x + i), dy = hn::LoadU(df, rays.direction_y + i),
               dz = hn::LoadU(df, rays.direction_z + i);
    auto below = hn::LoadU(df, t_below + i), above = hn::LoadU(df, t_above + i);
    for (int step = 0; step < steps; ++step) {
      const auto mid = hn::Mul(half, hn::Add(below, above));
      // origin + mid * direction, unfused as in the scalar code
      const auto value = lattice.Trilinear(hn::Add(ox, hn::Mul(mid, dx)), hn::Add(oy, hn::Mul(mid, dy)), hn::Add(oz, hn::Mul(mid, dz)));
      const auto inside = hn::Ge(value, level);  // false for NaN, as the scalar test
      above = hn::IfThenElse(inside, mid, above);
      below = hn::IfThenElse(inside, below, mid);
    }
    hn::StoreU(hn::Mul(half, hn::Add(below, above)), df, t_hit + i);
  }
}

template <ScalarType kType>
void SamplePointsOf(const SimdVolume& v, const float* HWY_RESTRICT x, const float* HWY_RESTRICT y,
                    const float* HWY_RESTRICT z, int count, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> df;
  const int lanes = int(hn::Lanes(df));
  const Lattice<decltype(df), kType, false> lattice(v);  // gathers, as the search (FirstAtOrAboveOf)
  for (int i = 0; i < count; i += lanes)
    hn::StoreU(lattice.Trilinear(hn::LoadU(df, x + i), hn::LoadU(df, y + i), hn::LoadU(df, z + i)), df, out + i);
}

// kLow, kHigh, kSum: which of the three are folded. Each mode reads one (MIP the maximum): folding
// only that one measured 4-12 % faster on the brain and chest MIP than folding all three.
template <ScalarType kType, bool kLow, bool kHigh, bool kSum>
int ReduceRunOf(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
                int first, int count, float stop_lo, float stop_hi, float* lo, float* hi, double* sum, int* skipped) {
  const hn::ScalableTag<float> df;
  const int lanes = int(hn::Lanes(df));
  const Lattice<decltype(df), kType> lattice(v);
  const RaySamples<decltype(df)> ray(df, origin, direction, t0, j, step);
  const auto stop_low = hn::Set(df, stop_lo), stop_high = hn::Set(df, stop_hi);
  constexpr bool floats = kType == ScalarType::f32;
  const auto all_lanes = hn::FirstN(df, size_t(lanes));
  auto low = hn::Set(df, kLow ? *lo : 0.0f), high = hn::Set(df, kHigh ? *hi : 0.0f), total = hn::Zero(df);
  int folded = count;
  for (int i = 0; i < count; i += lanes) {
    auto t = ray.T(df, first + i);
    auto value = lattice.Trilinear(ray.X(t), ray.Y(t), ray.Z(t));
    // NaN and ±Inf samples (only float voxels have them) are neither folded nor stop the run.
    auto finite = floats ? hn::IsFinite(value) : all_lanes;
    auto valid = hn::FirstN(df, size_t(count - i));
    auto stop = hn::And(hn::And(valid, finite), hn::Or(hn::Ge(value, stop_high), hn::Le(value, stop_low)));
    if (!hn::AllFalse(df, stop)) {  // fold up to and including the first stopping sample
      folded = i + int(hn::FindFirstTrue(df, stop)) + 1;
      valid = hn::FirstN(df, size_t(folded - i));
    }
    if constexpr (floats) {  // other voxels are always finite
      if (skipped) *skipped += int(hn::CountTrue(df, hn::AndNot(finite, valid)));
      valid = hn::And(valid, finite);
    }
    if constexpr (kLow) low = hn::IfThenElse(valid, hn::Min(low, value), low);
    if constexpr (kHigh) high = hn::IfThenElse(valid, hn::Max(high, value), high);
    if constexpr (kSum) total = hn::Add(total, hn::IfThenElseZero(valid, value));
    if (folded < count || i + lanes >= count) break;
  }
  if constexpr (kLow) *lo = hn::GetLane(hn::MinOfLanes(df, low));
  if constexpr (kHigh) *hi = hn::GetLane(hn::MaxOfLanes(df, high));
  if constexpr (kSum) *sum += double(hn::GetLane(hn::SumOfLanes(df, total)));
  return folded;
}

template <ScalarType kType>
int FirstAtOrAboveOf(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
                     int first, int count, float level, const std::uint8_t* cell_mask) {
  const hn::ScalableTag<float> df;
  const int lanes = int(hn::Lanes(df));
  // Gathers: with plain loads the chest isosurface read 1.026/1.026/1.033 (paired rounds, B/A).
  const Lattice<decltype(df), kType, false> lattice(v);
  const RaySamples<decltype(df)> ray(df, origin, direction, t0, j, step);
  const auto at_least = hn::Set(df, level);
  for (int i = 0; i < count; i += lanes) {
    auto t = ray.T(df, first + i);
    const auto cell = lattice.CellAt(ray.X(t), ray.Y(t), ray.Z(t));
    auto valid = hn::FirstN(df, size_t(count - i));
    if (cell_mask) {
      valid = hn::And(valid, lattice.InCellMask(cell_mask, cell));
      if (hn::AllFalse(df, valid)) continue;  // no cell of the vector reaches the level
    }
    const auto value = lattice.Trilinear(cell);
    auto hits = hn::And(valid, hn::Ge(value, at_least));  // false for NaN
    if constexpr (kType == ScalarType::f32) hits = hn::And(hits, hn::IsFinite(value));  // nor is +Inf a hit
    if (!hn::AllFalse(df, hits)) return i + int(hn::FindFirstTrue(df, hits));
  }
  return count;
}

// x^e for x >= 0, as std::pow: 0^0 = 1, 0^e = 0. A whole exponent up to 1024 (the usual
// Blinn-Phong shininess) by squaring: five multiplies for e = 20 instead of a log and an
// exp, the same number to a few ulps.
template <class DF, class V>
HWY_INLINE V Power(DF df, V x, float e) {
  if (e >= 0.0f && e <= 1024.0f && e == float(int(e))) {
    auto result = hn::Set(df, 1.0f), square = x;
    for (int bits = int(e); bits != 0; bits >>= 1) {
      if (bits & 1) result = hn::Mul(result, square);
      if (bits > 1) square = hn::Mul(square, square);
    }
    return result;
  }
  auto positive = hn::Gt(x, hn::Zero(df));
  auto safe = hn::IfThenElse(positive, x, hn::Set(df, 1.0f));
  auto p = hn::Exp(df, hn::Mul(hn::Set(df, e), hn::Log(df, safe)));
  return hn::IfThenElse(positive, p, hn::Set(df, e == 0.0f ? 1.0f : 0.0f));
}

// Moving lanes up by `shift` (lane i takes lane i - shift) with 1 in the lanes that
// empty: the steps of the prefix product, set up once per call.
template <class DF>
struct ShiftUpFillOne {
  using Indices = decltype(hn::IndicesFromVec(DF(), hn::Zero(hn::RebindToSigned<DF>())));
  Indices from;
  hn::Mask<DF> emptied;
  ShiftUpFillOne(DF df, int shift) {
    const hn::RebindToSigned<DF> di;
    auto lane = hn::Iota(di, 0);
    from = hn::IndicesFromVec(df, hn::Max(hn::Sub(lane, hn::Set(di, shift)), hn::Zero(di)));
    emptied = hn::RebindMask(df, hn::Lt(lane, hn::Set(di, shift)));
  }
  hn::Vec<DF> operator()(DF df, hn::Vec<DF> v) const {
    return hn::IfThenElse(emptied, hn::Set(df, 1.0f), hn::TableLookupLanes(v, from));
  }
};

// Blinn-Phong (DESIGN.md §5, as the scalar Marcher::shade) from the central
// differences f(p + h e_a) - f(p - h e_a) in index space, for the composite kernel (the samples
// of one ray) and shadeHits (one isosurface hit a lane).
template <class DF>
struct BlinnPhong {
  using VF = hn::Vec<DF>;
  VF m[9];  // gradient_to_world / (2h), column-major
  VF light[3], ambient, diffuse_k, specular_k;
  float specular, shininess;
  bool headlight;  // L and H come from Headlight (so H = 2L: Shade)
  BlinnPhong(DF df, const SimdComposite& s) : specular(s.specular), shininess(s.shininess), headlight(s.headlight) {
    const float inverse_2h = 1.0f / (2.0f * s.gradient_h);
    for (int c = 0; c < 9; ++c) m[c] = hn::Set(df, s.gradient_to_world[c] * inverse_2h);
    for (int c = 0; c < 3; ++c) light[c] = hn::Set(df, s.light_color[c]);
    ambient = hn::Set(df, s.ambient), diffuse_k = hn::Set(df, s.diffuse), specular_k = hn::Set(df, s.specular);
  }
  // 1 / |hv| of the half vector hv (not normalised: N·H takes the factor after the dot).
  static VF InverseLength(DF df, const VF* v) {
    return hn::Div(hn::Set(df, 1.0f), hn::Sqrt(hn::MulAdd(v[0], v[0], hn::MulAdd(v[1], v[1], hn::Mul(v[2], v[2])))));
  }
  // A headlight shines along the ray: L = -direction, H unnormalised as L - direction.
  static void Headlight(const VF direction[3], VF l[3], VF hv[3]) {
    for (int r = 0; r < 3; ++r) l[r] = hn::Neg(direction[r]), hv[r] = hn::Sub(l[r], direction[r]);
  }
  // A point light at `position`, seen from origin + t · direction (world).
  static void PointLight(DF df, const float position[3], const VF origin[3], const VF direction[3], VF t, VF l[3],
                         VF hv[3], VF& inv_h) {
    for (int r = 0; r < 3; ++r) l[r] = hn::Sub(hn::Set(df, position[r]), hn::MulAdd(t, direction[r], origin[r]));
    const auto inv_l = InverseLength(df, l);
    for (int r = 0; r < 3; ++r) l[r] = hn::Mul(l[r], inv_l);
    for (int r = 0; r < 3; ++r) hv[r] = hn::Sub(l[r], direction[r]);
    inv_h = InverseLength(df, hv);
  }
  // The shaded colour of `c` in the lanes of `shaded`.
  template <class M>
  void Shade(DF df, M shaded, VF dx, VF dy, VF dz, const VF l[3], const VF hv[3], VF inv_h, VF c[3]) const {
    const auto zero = hn::Zero(df);
    VF g[3];
    for (int r = 0; r < 3; ++r) g[r] = hn::MulAdd(m[r], dx, hn::MulAdd(m[3 + r], dy, hn::Mul(m[6 + r], dz)));
    auto len = hn::Sqrt(hn::MulAdd(g[0], g[0], hn::MulAdd(g[1], g[1], hn::Mul(g[2], g[2]))));
    auto inverse = hn::IfThenElseZero(hn::Gt(len, zero), hn::Div(hn::Set(df, -1.0f), len));
    // N·L as (g·L) / -|g|: the dot beside the square root and the division rather than after
    // them. A headlight's H is L - D = 2L exactly (Headlight: L = -D), so N·H is 2 N·L / |H|: one
    // multiply instead of a second dot product. The two together: brain composite 0.963 of the
    // time, chest composite 0.975 (docs/RENDERING.md).
    auto nl = hn::Mul(hn::MulAdd(g[0], l[0], hn::MulAdd(g[1], l[1], hn::Mul(g[2], l[2]))), inverse);
    auto diffuse = hn::Max(nl, zero);
    auto lit = hn::MulAdd(diffuse_k, diffuse, ambient);
    auto spec = zero;
    if (specular > 0.0f) {
      auto nh = headlight ? hn::Mul(nl, hn::Add(inv_h, inv_h))
                          : hn::Mul(hn::Mul(hn::MulAdd(g[0], hv[0], hn::MulAdd(g[1], hv[1], hn::Mul(g[2], hv[2]))), inverse), inv_h);
      spec = hn::Mul(specular_k, Power(df, hn::Max(nh, zero), shininess));
    }
    for (int r = 0; r < 3; ++r) c[r] = hn::IfThenElse(shaded, hn::Mul(hn::MulAdd(c[r], lit, spec), light[r]), c[r]);
  }
};

template <ScalarType kType>
void CompositeRaysOf(const SimdVolume& v, const SimdComposite& s, float step, float stop_transmittance,
                     CompositeJob* HWY_RESTRICT jobs, int job_count) {
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> di;
  using VF = hn::Vec<decltype(df)>;
  const int lanes = int(hn::Lanes(df));
  const Lattice<decltype(df), kType> lattice(v);
  const bool rows = s.gradient_h == 1.0f && lattice.rows;
  const bool cell_rows_usable = rows && s.shading && kType == ScalarType::u8;
  // With the y-pair copy a value alone is two gathers against the rows' four, which only pay
  // where the vector is visible and shaded: the rows are fetched first where the vector
  // before was visible, or where the vectors are compacted by the cell mask (below), since
  // 85 % of those show in the chest composite (both ways give the same numbers; 0.968 of the
  // time against the value first there). Without compacting, chest composite: 68 % of vectors
  // are transparent, brain composite 26 %.
  bool last_visible = false;
  const bool masked = s.cell_mask != nullptr;
  constexpr bool floats = kType == ScalarType::f32;  // only float voxels can be NaN or Inf
  // The TF entry by entry where the caller gives it (the renderer does where the volume's
  // plain_loads is set, which comes with the y-pair copy, so for 8-bit voxels): brain composite
  // 0.918/0.924/0.911, chest 1.036/0.950/0.922 (one thread, paired rounds, B/A, AMD EPYC),
  // images byte-identical.
  const bool tf_by_entry = kTfByEntry && kType == ScalarType::u8 && s.tf_rgba != nullptr;
  const auto all_lanes = hn::FirstN(df, size_t(lanes));
  const auto zero = hn::Zero(df), one = hn::Set(df, 1.0f);
  const auto tf_lo = hn::Set(df, s.tf_lo), tf_scale = hn::Set(df, s.tf_scale);
  const auto tf_last = hn::Set(df, float(s.tf_size - 1));
  const auto tf_last_cell = hn::Set(di, s.tf_size - 2);
  const auto before_visible = hn::Set(di, s.tf_visible_first_cell - 1), after_visible = hn::Set(di, s.tf_visible_last_cell + 1);
  const auto threshold = hn::Set(df, s.threshold);
  const BlinnPhong<decltype(df)> blinn_phong(df, s);
  const auto h = hn::Set(df, s.gradient_h);
  // The ray of the current job: its samples, its world origin and direction for the light
  // vectors, and with a headlight L and H, the same for every sample of it (and H's length, a
  // square root and a division), made once per ray.
  // (Zeros until the first job sets them, so that no path reads a vector left unset.)
  const float no_ray[3] = {0.0f, 0.0f, 0.0f};
  RaySamples<decltype(df)> ray(df, no_ray, no_ray, 0.0f, 0.5f, step);
  VF wo[3] = {zero, zero, zero}, wd[3] = {zero, zero, zero};
  VF headlight_l[3] = {zero, zero, zero}, headlight_hv[3] = {zero, zero, zero}, headlight_inv_h = zero;
  float T = 1.0f;
  // The weighted colours, summed across the lanes once per ray rather than once a vector.
  VF rgb_sum[3] = {zero, zero, zero};
  const SampleRange* ranges = nullptr;
  int range_count = 0;
  auto startJob = [&](const CompositeJob& job) HWY_ATTR {
    ray = RaySamples<decltype(df)>(df, job.origin, job.direction, job.t0, job.j, step);
    for (int r = 0; r < 3; ++r) wo[r] = hn::Set(df, job.world_origin[r]), wd[r] = hn::Set(df, job.world_direction[r]);
    BlinnPhong<decltype(df)>::Headlight(wd, headlight_l, headlight_hv);
    headlight_inv_h = BlinnPhong<decltype(df)>::InverseLength(df, headlight_hv);
    T = *job.transmittance;
    for (int ch = 0; ch < 3; ++ch) rgb_sum[ch] = zero;
    ranges = job.ranges, range_count = job.range_count;
  };
  auto finishJob = [&](CompositeJob& job, int used) HWY_ATTR {
    for (int ch = 0; ch < 3; ++ch) job.color[ch] += hn::GetLane(hn::SumOfLanes(df, rgb_sum[ch]));
    *job.transmittance = T;
    job.used = used;
  };
  constexpr int kMaxLanes = HWY_MAX_BYTES / sizeof(float);
  int shift_count = 0;  // log2(lanes) steps of 1, 2, 4, ...
  std::optional<ShiftUpFillOne<decltype(df)>> shifts[8];
  for (int shift = 1; shift < lanes; shift *= 2) shifts[shift_count++].emplace(df, shift);

  // One loop over the vectors of all the jobs' ranges (a loop per range measured 6 % slower:
  // brain composite, the compiler spilled more).
  int job = -1;
  bool job_open = false;  // the job's colour and transmittance not yet stored
  int range = 0, first = 0, count = 0;
  int done = 0;  // the job's samples in the ranges before this one
  // Compacting (SimdComposite::compact): the samples of a piece of the job's ranges whose cell
  // can hold a visible value (the others are transparent), gathered in order before any is
  // fetched, so that the vectors hold only those: candidate[0, vectors) their sample indices.
  // Otherwise every sample of the range in turn (vectors = count). The current range's samples
  // before piece_end are gathered. (Tested a vector at a time as they are fetched instead, the
  // chest composite took 0.947 of the time, against 0.88 so; pieces of 512 samples that run on
  // into the job's next ranges, against pieces of 256 within a range: 0.931, docs/RENDERING.md.)
  const bool compacting = masked && s.compact;
  constexpr int kPiece = 512;
  alignas(64) int32_t candidate[kPiece + kMaxLanes];
  int vectors = 0, piece_end = 0;
  const auto iota = hn::Iota(di, 0);
  // A piece runs on into the job's next ranges until it has tested kPiece samples (the
  // candidates are sample indices of the ray, whatever their range; the piece's tests then
  // overlap for longer before its vectors need them).
  auto gatherPiece = [&]() HWY_ATTR {
    vectors = 0;
    int tested = 0;
    for (;;) {
      const int end = std::max(piece_end, std::min(count, piece_end + (kPiece - tested)));
      for (int k = piece_end; k < end; k += lanes) {
        const auto t = ray.T(df, first + k);
        const auto in = hn::And(hn::FirstN(df, size_t(end - k)), lattice.InCellMask(s.cell_mask, lattice.CellAt(ray.X(t), ray.Y(t), ray.Z(t))));
        hn::StoreU(hn::Compress(hn::Add(iota, hn::Set(di, first + k)), hn::RebindMask(di, in)), di, candidate + vectors);
        vectors += int(hn::CountTrue(df, in));
      }
      tested += end - piece_end;
      piece_end = end;
      if (tested >= kPiece || piece_end < count || range + 1 >= range_count) break;
      done += std::max(count, 0);  // on into the job's next range
      ++range;
      first = ranges[range].begin, count = ranges[range].end - first, piece_end = 0;
    }
    hn::StoreU(hn::Zero(di), di, candidate + vectors);  // the last vector's lanes past the list
  };
  // The job's samples up to and including its sample k (a stopped ray's `used`): the ranges
  // before k's counted whole. Once per stopped ray.
  auto samplesThrough = [&](int k) {
    int r = 0, before = 0;
    while (r + 1 < range_count && k >= ranges[r + 1].begin) before += std::max(ranges[r].end - ranges[r].begin, 0), ++r;
    return before + k - ranges[r].begin + 1;
  };
  for (int i = 0;; i += lanes) {
    if (i >= vectors) {
      if (compacting && (piece_end < count || range + 1 < range_count)) {  // the job's next piece
        gatherPiece();
        i = -lanes;
        continue;
      }
      // on to the next range, or the next job
      done += std::max(count, 0);
      count = 0, vectors = 0, piece_end = 0;
      if (++range >= range_count) {
        if (job_open) finishJob(jobs[job], done);
        if (++job >= job_count) break;
        startJob(jobs[job]);
        job_open = true, range = 0, done = 0, i = -lanes;
        if (range_count == 0) continue;
      }
      first = ranges[range].begin, count = ranges[range].end - first, i = -lanes;
      vectors = compacting ? 0 : count;
      last_visible = false;  // the vector before lies beyond a gap
      continue;
    }
    const auto t = compacting ? ray.At(df, hn::Load(di, candidate + i)) : ray.T(df, first + i);
    auto px = ray.X(t), py = ray.Y(t), pz = ray.Z(t);
    // Not compacting, with a cell mask, a vector after a transparent one is first tested against
    // it: where no lane's cell can hold a visible value, the vector is transparent without a
    // fetch (after a visible vector the next is most often visible too, and is not tested).
    const bool test_mask = masked && !compacting && !last_visible;
    typename Lattice<decltype(df), kType>::Cell sample_cell;
    if (test_mask) {
      sample_cell = lattice.CellAt(px, py, pz);
      if (hn::AllFalse(df, hn::And(hn::FirstN(df, size_t(vectors - i)), lattice.InCellMask(s.cell_mask, sample_cell)))) continue;
    }
    // 8-bit voxels with shading on: where every lane of the run is inside the row stencil,
    // the cell's own four rows give the value and are kept for the gradient, which then needs
    // eight more rows instead of twelve (a row of four 8-bit voxels is one gather, as is the
    // voxel pair Trilinear reads).
    typename Lattice<decltype(df), kType>::CellRows cell_rows;
    const bool from_cell_rows =
        cell_rows_usable && (last_visible || compacting || !lattice.y_pairs) && hn::AllTrue(df, hn::Or(hn::Not(hn::FirstN(df, size_t(vectors - i))), lattice.RowInterior(px, py, pz)));
    VF value;
    if (from_cell_rows) {
      cell_rows = lattice.FetchCellRows(px, py, pz);
      value = lattice.CellValue(cell_rows);
    } else {
      value = test_mask ? lattice.Trilinear(sample_cell) : lattice.Trilinear(px, py, pz);
    }

    // The TF, as TransferTable::lookup: a value that is not finite is transparent (entry 0).
    // The lanes of this run. Made again here rather than kept from the test above: keeping that
    // mask alive across the fetches measured 5 % slower (brain composite, both binaries at once).
    const auto in_run = hn::FirstN(df, size_t(vectors - i));
    auto finite = floats ? hn::IsFinite(value) : all_lanes;
    auto x = hn::IfThenElseZero(finite, hn::Min(hn::Max(hn::Mul(hn::Sub(value, tf_lo), tf_scale), zero), tf_last));
    auto cell = hn::Min(TruncateInRange(di, x), tf_last_cell);
    auto f = hn::Sub(x, hn::ConvertTo(df, cell));
    // Cells whose two ends are transparent give alpha 0 exactly: when every lane falls in
    // one, the lookups are not made.
    auto may_show = hn::RebindMask(df, hn::And(hn::Gt(cell, before_visible), hn::Lt(cell, after_visible)));
    last_visible = false;
    if (hn::AllFalse(df, hn::And(in_run, may_show))) continue;
    const auto entry_bytes = hn::ShiftLeft<2>(cell);  // entries `cell` and `cell` + 1 of a channel
    auto tf = [&](int ch) {
      hn::Vec<decltype(di)> first_entry, second_entry;
      WordPairs(di, reinterpret_cast<const int32_t*>(s.tf_channels + ch * s.tf_size), entry_bytes, first_entry, second_entry);
      const auto e0 = hn::BitCast(df, first_entry), e1 = hn::BitCast(df, second_entry);
      return hn::Add(e0, hn::Mul(hn::Sub(e1, e0), f));
    };
    VF c[4];
    if (tf_by_entry) {  // all four channels at once, by plain loads
      VF entries[8];
      TfEntriesPlainly(df, s.tf_rgba, cell, entries);
      for (int ch = 0; ch < 4; ++ch) c[ch] = hn::Add(entries[ch], hn::Mul(hn::Sub(entries[4 + ch], entries[ch]), f));
    } else {
      c[3] = hn::IfThenElseZero(finite, tf(3));
    }
    // Alpha first: where every sample is transparent, the colour is not read (0 is stored).
    auto visible = hn::And(in_run, hn::Gt(c[3], zero));
    if (hn::AllFalse(df, visible)) {
      continue;  // transparent: nothing to blend, the transmittance stays
    }
    last_visible = true;
    if (!tf_by_entry)
      for (int ch = 0; ch < 3; ++ch) c[ch] = tf(ch);

    auto shaded = hn::And(visible, hn::Ge(value, threshold));
    if (s.shading && !hn::AllFalse(df, shaded)) {
      VF dx, dy, dz;
      if (from_cell_rows) {
        lattice.CellDifferences(cell_rows, dx, dy, dz);
      } else if (rows && hn::AllTrue(df, hn::Or(hn::Not(shaded), lattice.RowInterior(px, py, pz)))) {
        lattice.RowDifferences(px, py, pz, dx, dy, dz);
      } else {
        dx = hn::Sub(lattice.Trilinear(hn::Add(px, h), py, pz), lattice.Trilinear(hn::Sub(px, h), py, pz));
        dy = hn::Sub(lattice.Trilinear(px, hn::Add(py, h), pz), lattice.Trilinear(px, hn::Sub(py, h), pz));
        dz = hn::Sub(lattice.Trilinear(px, py, hn::Add(pz, h)), lattice.Trilinear(px, py, hn::Sub(pz, h)));
      }
      VF l[3], hv[3];
      auto inv_h = headlight_inv_h;
      if (s.headlight) {
        for (int r = 0; r < 3; ++r) l[r] = headlight_l[r], hv[r] = headlight_hv[r];
      } else {
        BlinnPhong<decltype(df)>::PointLight(df, s.light_position, wo, wd, t, l, hv, inv_h);
      }
      blinn_phong.Shade(df, shaded, dx, dy, dz, l, hv, inv_h, c);
    }
    // Front to back: T_i = T · prod_{k < i} (1 - alpha_k) by a log-step prefix product
    // across the lanes; the ray stops after the first sample whose T_{i+1} reaches the
    // early-exit transmittance.
    auto through = hn::IfThenElse(in_run, hn::Sub(one, c[3]), one);  // 1 - alpha per sample
    for (int step = 0; step < shift_count; ++step) through = hn::Mul(through, (*shifts[step])(df, through));
    const auto before = hn::Set(df, T);
    auto after = hn::Mul(before, through);  // T after each sample
    auto entering = lanes > 1 ? hn::Mul(before, (*shifts[0])(df, through)) : before;  // T before each sample
    auto stops = hn::And(in_run, hn::Le(after, hn::Set(df, stop_transmittance)));
    const bool stopped = !hn::AllFalse(df, stops);
    const int used = stopped ? int(hn::FindFirstTrue(df, stops)) + 1 : std::min(lanes, vectors - i);
    auto weight = hn::IfThenElseZero(hn::FirstN(df, size_t(used)), hn::Mul(entering, c[3]));
    for (int ch = 0; ch < 3; ++ch) rgb_sum[ch] = hn::MulAdd(weight, c[ch], rgb_sum[ch]);
    alignas(64) float lanes_after[kMaxLanes];
    hn::Store(after, df, lanes_after);
    T = lanes_after[used - 1];
    if (stopped) {  // on to the next job
      finishJob(jobs[job], compacting ? samplesThrough(candidate[i + used - 1]) : done + i + used);
      job_open = false, range = range_count, count = 0, vectors = 0, piece_end = 0, i = -lanes;
    }
  }
}

void MakePrimaryRays(const RenderParams& p, int x0, int y, int count, PrimaryRays& rays) {
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> di;
  using VF = hn::Vec<decltype(df)>;
  const int lanes = int(hn::Lanes(df));
  const float v = 1.0f - (float(y) + 0.5f) / float(p.image.y) * 2.0f;  // the row's, as the x below
  const bool perspective = p.cameraPosition.w == 0.0f;
  const float infinity = std::numeric_limits<float>::infinity();
  const glm::mat4& m = p.indexFromWorld;
  // a·v0 + b·v1 + c·v2, the same sums for the directions' rows and the clip planes.
  auto dot3 = [&](float a, float b, float c, const VF v[3]) HWY_ATTR {
    return hn::Add(hn::Add(hn::Mul(hn::Set(df, a), v[0]), hn::Mul(hn::Set(df, b), v[1])), hn::Mul(hn::Set(df, c), v[2]));
  };
  for (int i = 0; i < count; i += lanes) {
    const auto x = hn::ConvertTo(df, hn::Add(hn::Iota(di, 0), hn::Set(di, x0 + i)));
    const auto u = hn::Sub(hn::Mul(hn::Div(hn::Add(x, hn::Set(df, 0.5f)), hn::Set(df, float(p.image.x))), hn::Set(df, 2.0f)),
                           hn::Set(df, 1.0f));
    VF o[3], d[3];
    if (perspective) {  // forward + u·tan(fov/2)·aspect·right + v·tan(fov/2)·up, normalised
      const float tan_half = p.cameraForward.w, aspect = p.cameraRight.w;
      const auto across = hn::Mul(hn::Mul(u, hn::Set(df, tan_half)), hn::Set(df, aspect));
      const float up = v * tan_half;
      for (int c = 0; c < 3; ++c) {
        d[c] = hn::Add(hn::Add(hn::Set(df, p.cameraForward[c]), hn::Mul(across, hn::Set(df, p.cameraRight[c]))),
                       hn::Set(df, up * p.cameraUp[c]));
        o[c] = hn::Set(df, p.cameraPosition[c]);
      }
      const auto inverse_length =
          hn::Div(hn::Set(df, 1.0f), hn::Sqrt(hn::Add(hn::Add(hn::Mul(d[0], d[0]), hn::Mul(d[1], d[1])), hn::Mul(d[2], d[2]))));
      for (int c = 0; c < 3; ++c) d[c] = hn::Mul(d[c], inverse_length);
    } else {  // parallel rays from the pixel's place on the image plane
      const float h = p.cameraUp.w, aspect = p.cameraRight.w;
      const auto across = hn::Mul(u, hn::Set(df, h * aspect * 0.5f));
      const float up = v * (h * 0.5f);
      for (int c = 0; c < 3; ++c) {
        o[c] = hn::Add(hn::Add(hn::Set(df, p.cameraPosition[c]), hn::Mul(across, hn::Set(df, p.cameraRight[c]))),
                       hn::Set(df, up * p.cameraUp[c]));
        d[c] = hn::Set(df, p.cameraForward[c]);
      }
    }
    VF io[3], id[3];
    for (int r = 0; r < 3; ++r) {
      io[r] = hn::Add(hn::Add(hn::Mul(hn::Set(df, m[0][r]), o[0]), hn::Mul(hn::Set(df, m[1][r]), o[1])),
                      hn::Add(hn::Mul(hn::Set(df, m[2][r]), o[2]), hn::Set(df, m[3][r])));
      id[r] = dot3(m[0][r], m[1][r], m[2][r], d);
    }
    // Slab test against the volume box; a ray parallel to a slab is in it or misses the box.
    auto t0 = hn::Zero(df), t1 = hn::Set(df, infinity);
    const auto none = hn::Set(df, -1.0f);
    for (int a = 0; a < 3; ++a) {
      const auto lo = hn::Set(df, -0.5f), hi = hn::Set(df, p.dims[a] - 0.5f);
      const auto parallel = hn::Lt(hn::Abs(id[a]), hn::Set(df, 1e-12f));
      const auto outside = hn::Or(hn::Lt(io[a], lo), hn::Gt(io[a], hi));
      const auto ta = hn::Div(hn::Sub(lo, io[a]), id[a]), tb = hn::Div(hn::Sub(hi, io[a]), id[a]);
      t0 = hn::IfThenElse(parallel, t0, hn::Max(t0, hn::Min(ta, tb)));
      t1 = hn::IfThenElse(parallel, hn::IfThenElse(outside, none, t1), hn::Min(t1, hn::Max(ta, tb)));
    }
    // Each clip plane keeps the side where a·i + b·j + c·k + d < 0.
    for (int k = 0; k < p.mode.z; ++k) {
      const glm::vec4& plane = p.clipPlanes[k];
      const auto at_origin = hn::Add(dot3(plane.x, plane.y, plane.z, io), hn::Set(df, plane.w));
      const auto slope = dot3(plane.x, plane.y, plane.z, id);
      const auto zero = hn::Zero(df);
      const auto parallel = hn::Eq(slope, zero);
      const auto t = hn::Div(hn::Neg(at_origin), slope);
      const auto kept_side = hn::Lt(at_origin, zero);  // where a parallel ray is kept
      t1 = hn::IfThenElse(parallel, hn::IfThenElse(kept_side, t1, none), hn::IfThenElse(hn::Gt(slope, zero), hn::Min(t1, t), t1));
      t0 = hn::IfThenElse(hn::Lt(slope, zero), hn::Max(t0, t), t0);
    }
    for (int c = 0; c < 3; ++c) {
      hn::Store(io[c], df, rays.origin[c] + i);
      hn::Store(id[c], df, rays.direction[c] + i);
      hn::Store(hn::Div(hn::Set(df, 1.0f), id[c]), df, rays.inverse_direction[c] + i);
      hn::Store(o[c], df, rays.world_origin[c] + i);
      hn::Store(d[c], df, rays.world_direction[c] + i);
    }
    hn::Store(t0, df, rays.t0 + i);
    hn::Store(t1, df, rays.t1 + i);
  }
}

void ShadeHits(const SimdComposite& s, const RayBatch& world_rays, const float* HWY_RESTRICT t_hit,
               const float* HWY_RESTRICT dx, const float* HWY_RESTRICT dy, const float* HWY_RESTRICT dz, int count,
               float* HWY_RESTRICT red, float* HWY_RESTRICT green, float* HWY_RESTRICT blue) {
  const hn::ScalableTag<float> df;
  using VF = hn::Vec<decltype(df)>;
  using Light = BlinnPhong<decltype(df)>;
  const int lanes = int(hn::Lanes(df));
  const Light blinn_phong(df, s);
  const auto every_lane = hn::FirstN(df, size_t(lanes));
  for (int i = 0; i < count; i += lanes) {
    const VF wo[3] = {hn::LoadU(df, world_rays.origin_x + i), hn::LoadU(df, world_rays.origin_y + i),
                      hn::LoadU(df, world_rays.origin_z + i)};
    const VF wd[3] = {hn::LoadU(df, world_rays.direction_x + i), hn::LoadU(df, world_rays.direction_y + i),
                      hn::LoadU(df, world_rays.direction_z + i)};
    VF l[3], hv[3], inv_h;
    if (s.headlight) {
      Light::Headlight(wd, l, hv);
      inv_h = Light::InverseLength(df, hv);
    } else {
      Light::PointLight(df, s.light_position, wo, wd, hn::LoadU(df, t_hit + i), l, hv, inv_h);
    }
    VF c[3] = {hn::LoadU(df, red + i), hn::LoadU(df, green + i), hn::LoadU(df, blue + i)};
    blinn_phong.Shade(df, every_lane, hn::LoadU(df, dx + i), hn::LoadU(df, dy + i), hn::LoadU(df, dz + i), l, hv, inv_h, c);
    hn::StoreU(c[0], df, red + i), hn::StoreU(c[1], df, green + i), hn::StoreU(c[2], df, blue + i);
  }
}

// Calls body(std::integral_constant<ScalarType, type>) for the volume's voxel type, one of
// those simdSupports accepts.
template <class Body>
HWY_INLINE decltype(auto) ForVoxelType(ScalarType type, Body&& body) {
  switch (type) {
    case ScalarType::u16: return body(std::integral_constant<ScalarType, ScalarType::u16>());
    case ScalarType::i16: return body(std::integral_constant<ScalarType, ScalarType::i16>());
    case ScalarType::f32: return body(std::integral_constant<ScalarType, ScalarType::f32>());
    default: return body(std::integral_constant<ScalarType, ScalarType::u8>());
  }
}

void SampleRun(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
               int first, int count, float* HWY_RESTRICT out) {
  ForVoxelType(v.type, [&](auto type) { SampleRunOf<decltype(type)::value>(v, origin, direction, t0, j, step, first, count, out); });
}

void BisectCrossings(const SimdVolume& v, const RayBatch& rays, int count, const float* HWY_RESTRICT t_below,
                     const float* HWY_RESTRICT t_above, float iso, int steps, float* HWY_RESTRICT t_hit) {
  ForVoxelType(v.type, [&](auto type) {
    BisectCrossingsOf<decltype(type)::value>(v, rays, count, t_below, t_above, iso, steps, t_hit);
  });
}

void SamplePoints(const SimdVolume& v, const float* HWY_RESTRICT x, const float* HWY_RESTRICT y,
                  const float* HWY_RESTRICT z, int count, float* HWY_RESTRICT out) {
  ForVoxelType(v.type, [&](auto type) { SamplePointsOf<decltype(type)::value>(v, x, y, z, count, out); });
}

int FirstAtOrAbove(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
                   int first, int count, float level, const std::uint8_t* cell_mask) {
  return ForVoxelType(v.type, [&](auto type) {
    return FirstAtOrAboveOf<decltype(type)::value>(v, origin, direction, t0, j, step, first, count, level, cell_mask);
  });
}

int ReduceRun(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
              int first, int count, float stop_lo, float stop_hi, float* lo, float* hi, double* sum, int* skipped) {
  return ForVoxelType(v.type, [&](auto type) {
    auto folding = [&](auto low, auto high, auto total) {  // std::bool_constant: which to fold
      return ReduceRunOf<decltype(type)::value, decltype(low)::value, decltype(high)::value, decltype(total)::value>(
          v, origin, direction, t0, j, step, first, count, stop_lo, stop_hi, lo, hi, sum, skipped);
    };
    using Yes = std::true_type;
    using No = std::false_type;
    if (!lo && hi && !sum) return folding(No(), Yes(), No());
    if (lo && !hi && !sum) return folding(Yes(), No(), No());
    if (!lo && !hi && sum) return folding(No(), No(), Yes());
    VOXRAY_CHECK(lo && hi && sum);
    return folding(Yes(), Yes(), Yes());
  });
}

void CompositeRays(const SimdVolume& v, const SimdComposite& s, float step, float stop_transmittance,
                   CompositeJob* HWY_RESTRICT jobs, int job_count) {
  ForVoxelType(v.type, [&](auto type) {
    CompositeRaysOf<decltype(type)::value>(v, s, step, stop_transmittance, jobs, job_count);
  });
}

void WalkBricks(const float* HWY_RESTRICT keys, int key_shift, bool negate, BrickWalk& w, int count) {
  const hn::CappedTag<float, BrickWalk::kLanes> df;  // the lanes of a group divide kLanes
  const hn::RebindToSigned<decltype(df)> di;
  const int lanes = int(hn::Lanes(df));
  const auto infinity = hn::Set(df, std::numeric_limits<float>::infinity());
  const auto one = hn::Set(di, 1);
  auto keyOf = [&](hn::Vec<decltype(di)> index) HWY_ATTR {
    const auto key = hn::GatherIndex(df, keys, hn::ShiftLeftSame(index, key_shift));
    return negate ? hn::Neg(key) : key;
  };
  for (int g = 0; g < count; g += lanes) {
    auto tx = hn::Load(df, w.next[0] + g), ty = hn::Load(df, w.next[1] + g), tz = hn::Load(df, w.next[2] + g);
    const auto dx = hn::Load(df, w.delta[0] + g), dy = hn::Load(df, w.delta[1] + g), dz = hn::Load(df, w.delta[2] + g);
    auto lx = hn::Load(di, w.left[0] + g), ly = hn::Load(di, w.left[1] + g), lz = hn::Load(di, w.left[2] + g);
    const auto sx = hn::Load(di, w.index_step[0] + g), sy = hn::Load(di, w.index_step[1] + g),
               sz = hn::Load(di, w.index_step[2] + g);
    auto index = hn::Load(di, w.index + g);
    const auto t1 = hn::Load(df, w.t1 + g), bar = hn::Load(df, w.bar + g);
    auto walking = hn::RebindMask(df, hn::Ne(hn::Load(di, w.walking + g), hn::Zero(di)));
    auto slots = hn::Zero(di);  // per lane: the slots filled
    // Per lane: bit s of slots 0-31 and of slots 32-63 where slot s's key passes, set in vectors
    // (one select a step) and joined into w.passes after the last step.
    auto passes_low = hn::Zero(di), passes_high = hn::Zero(di);
    // Records slot s of the walking lanes: the brick entered at t with key `key`.
    auto record = [&](int s, hn::Vec<decltype(df)> t, hn::Vec<decltype(df)> key) HWY_ATTR {
      hn::Store(t, df, w.t_entry[s] + g);
      hn::Store(key, df, w.key[s] + g);
      slots = hn::IfThenElse(hn::RebindMask(di, walking), hn::Set(di, s + 1), slots);
      const auto passing = hn::RebindMask(di, hn::And(walking, hn::Gt(key, bar)));
      if (s < 32) {
        passes_low = hn::IfThenElse(passing, hn::Or(passes_low, hn::Set(di, int32_t(uint32_t(1) << s))), passes_low);
      } else {
        passes_high = hn::IfThenElse(passing, hn::Or(passes_high, hn::Set(di, int32_t(uint32_t(1) << (s - 32)))), passes_high);
      }
    };
    int s = 0;
    auto last_t = hn::Load(df, w.entry + g), last_key = keyOf(index);
    if (!w.started) record(s++, last_t, last_key);  // the brick the ray starts in (entered at -infinity)
    for (; s < kBrickWalkSlots && !hn::AllFalse(df, walking); ++s) {
      // The axis whose boundary comes first (ties to x, then y), as the scalar walk.
      const auto on_x = hn::And(hn::Le(tx, ty), hn::Le(tx, tz));
      const auto on_y = hn::AndNot(on_x, hn::Le(ty, tz));
      const auto on_z = hn::Not(hn::Or(on_x, on_y));
      const auto t = hn::IfThenElse(on_x, tx, hn::IfThenElse(on_y, ty, tz));
      walking = hn::And(walking, hn::Lt(t, t1));  // no brick is entered at or past t1
      const auto ix = hn::RebindMask(di, on_x), iy = hn::RebindMask(di, on_y), iz = hn::RebindMask(di, on_z);
      const auto left = hn::IfThenElse(ix, lx, hn::IfThenElse(iy, ly, lz));
      const auto at_edge = hn::RebindMask(df, hn::Eq(left, hn::Zero(di)));  // the grid ends on this axis
      const auto moved = hn::AndNot(at_edge, walking);
      // The axis crossed: its next boundary (none where the grid ends), one brick fewer left.
      auto crossed = [&](hn::Mask<decltype(df)> on, hn::Vec<decltype(df)> t_axis, hn::Vec<decltype(df)> d) HWY_ATTR {
        return hn::IfThenElse(hn::And(on, walking), hn::IfThenElse(at_edge, infinity, hn::Add(t_axis, d)), t_axis);
      };
      tx = crossed(on_x, tx, dx), ty = crossed(on_y, ty, dy), tz = crossed(on_z, tz, dz);
      const auto im = hn::RebindMask(di, moved);
      lx = hn::IfThenElse(hn::And(im, ix), hn::Sub(lx, one), lx);
      ly = hn::IfThenElse(hn::And(im, iy), hn::Sub(ly, one), ly);
      lz = hn::IfThenElse(hn::And(im, iz), hn::Sub(lz, one), lz);
      index = hn::IfThenElse(im, hn::Add(index, hn::IfThenElse(ix, sx, hn::IfThenElse(iy, sy, sz))), index);
      // Where no brick was entered the slot repeats the last one, so that a stretch of passing
      // bricks runs on through it.
      last_key = hn::IfThenElse(moved, keyOf(index), last_key);
      last_t = hn::IfThenElse(moved, t, last_t);
      record(s, last_t, last_key);
    }
    hn::Store(tx, df, w.next[0] + g), hn::Store(ty, df, w.next[1] + g), hn::Store(tz, df, w.next[2] + g);
    hn::Store(lx, di, w.left[0] + g), hn::Store(ly, di, w.left[1] + g), hn::Store(lz, di, w.left[2] + g);
    hn::Store(index, di, w.index + g);
    hn::Store(last_t, df, w.entry + g);
    hn::Store(hn::IfThenElseZero(hn::RebindMask(di, walking), one), di, w.walking + g);
    hn::Store(slots, di, w.slots + g);
    alignas(64) int32_t low[hn::MaxLanes(decltype(di)())], high[hn::MaxLanes(decltype(di)())];
    hn::Store(passes_low, di, low), hn::Store(passes_high, di, high);
    for (int i = 0; i < lanes; ++i) w.passes[g + i] = uint64_t(uint32_t(low[i])) | uint64_t(uint32_t(high[i])) << 32;
  }
}

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }
int FloatLanes() { return int(hn::Lanes(hn::ScalableTag<float>())); }

// out[2x] = row[x], out[2x + 1] = next[x] for x < n: one row of the y-pair copy, a vector of
// each row at a time.
void InterleaveRows(const uint8_t* HWY_RESTRICT row, const uint8_t* HWY_RESTRICT next, size_t n,
                    uint8_t* HWY_RESTRICT out) {
  const hn::ScalableTag<uint8_t> d;
  const size_t lanes = hn::Lanes(d);
  size_t x = 0;
  for (; x + lanes <= n; x += lanes) hn::StoreInterleaved2(hn::LoadU(d, row + x), hn::LoadU(d, next + x), d, out + 2 * x);
  for (; x < n; ++x) out[2 * x] = row[x], out[2 * x + 1] = next[x];
}

}  // namespace HWY_NAMESPACE
}  // namespace voxray
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace voxray {

HWY_EXPORT(SampleRun);
HWY_EXPORT(BisectCrossings);
HWY_EXPORT(SamplePoints);
HWY_EXPORT(CompositeRays);
HWY_EXPORT(ReduceRun);
HWY_EXPORT(FirstAtOrAbove);
HWY_EXPORT(TargetName);
HWY_EXPORT(FloatLanes);
HWY_EXPORT(InterleaveRows);
HWY_EXPORT(MakePrimaryRays);
HWY_EXPORT(ShadeHits);
HWY_EXPORT(WalkBricks);

bool simdSupports(const Volume& volume) {
  bool type_ok = volume.type == ScalarType::u8 || volume.type == ScalarType::u16 || volume.type == ScalarType::i16 ||
                 volume.type == ScalarType::f32;
  // 32-bit byte offsets, and at least one 32-bit word of data for the gathers.
  return type_ok && volume.byteCount() < (std::size_t(1) << 31) && volume.byteCount() >= 4;
}

YPairCopy yPairs(const Volume& volume, int threads) {
  YPairCopy pairs;
  const std::size_t nx = volume.dims[0], ny = volume.dims[1], nz = volume.dims[2];
  // The gathers take signed 32-bit byte offsets: twice the voxel count must fit (1 G voxels).
  const bool offsets_fit = 2 * volume.data.size() + 4 < (std::size_t(1) << 31);
  if (volume.type != ScalarType::u8 || nx < 2 || !simdSupports(volume) || !offsets_fit) return pairs;
  // A copy of the voxels held beside them: both must fit the memory budget (core/memory_budget.h),
  // as the GL renderer's converted copy must. Without it the sampler reads the volume itself:
  // the same numbers, a few per cent slower.
  const std::size_t copy_bytes = 2 * volume.data.size() + 4;
  if (!overBudget(volume.data.size() + copy_bytes).empty()) return pairs;
  pairs.byte_count = copy_bytes;
  pairs.bytes.reset(new std::uint8_t[pairs.byte_count]);
  std::fill_n(pairs.bytes.get() + pairs.byte_count - 4, 4, std::uint8_t(0));
  const std::uint8_t* v = reinterpret_cast<const std::uint8_t*>(volume.data.data());
  // By planes on the caller's threads: most of the time is the kernel's first touch of each page
  // (the brain's 70 MB took ~70 ms on one thread, zeroed first). parallelFor, as the renderer's
  // tiles, so that ThreadSanitizer builds check the planes' writes, not TBB's scheduler.
  tbb::task_arena arena(workerCount(threads));
  parallelFor(arena, tbb::blocked_range<std::size_t>(0, nz), [&](const tbb::blocked_range<std::size_t>& planes) {
    for (std::size_t z = planes.begin(); z < planes.end(); ++z)
      for (std::size_t y = 0; y < ny; ++y) {
        const std::uint8_t* row = v + (z * ny + y) * nx;
        HWY_DYNAMIC_DISPATCH(InterleaveRows)(row, y + 1 < ny ? row + nx : row, nx, pairs.bytes.get() + 2 * (z * ny + y) * nx);
      }
  });
  return pairs;
}

std::vector<float> channelMajor(const float* rgba, int entries) {
  std::vector<float> channels(4 * std::size_t(entries));
  for (int e = 0; e < entries; ++e)
    for (int c = 0; c < 4; ++c) channels[std::size_t(c) * entries + e] = rgba[4 * e + c];
  return channels;
}

SimdVolume makeSimdVolume(const Volume& volume, const YPairCopy* y_pairs) {
  SimdVolume v;
  if (y_pairs && !y_pairs->empty() && volume.type == ScalarType::u8) v.y_pairs = y_pairs->data();
  v.plain_loads = v.y_pairs != nullptr && simdPrefersPlainLoads();
  v.data = reinterpret_cast<const std::uint8_t*>(volume.data.data());
  v.bytes = volume.data.size();
  v.type = volume.type;
  v.stride_y = std::int32_t(volume.dims[0]);
  v.stride_z = std::int32_t(volume.dims[0] * volume.dims[1]);
  v.dx = volume.dims[0] > 1 ? 1 : 0;
  v.dy = volume.dims[1] > 1 ? v.stride_y : 0;
  v.dz = volume.dims[2] > 1 ? v.stride_z : 0;
  for (int a = 0; a < 3; ++a) {
    v.max[a] = float(volume.dims[a] - 1);
    v.lower_max[a] = std::int32_t(std::max<std::int64_t>(volume.dims[a] - 2, 0));
  }
  return v;
}

void sampleRun(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
               float step, int first, int count, float* out) {
  HWY_DYNAMIC_DISPATCH(SampleRun)(volume, origin, direction, t0, j, step, first, count, out);
}

void bisectCrossings(const SimdVolume& volume, const RayBatch& rays, int count, const float* t_below,
                     const float* t_above, float iso, int steps, float* t_hit) {
  HWY_DYNAMIC_DISPATCH(BisectCrossings)(volume, rays, count, t_below, t_above, iso, steps, t_hit);
}

void samplePoints(const SimdVolume& volume, const float* x, const float* y, const float* z, int count, float* out) {
  HWY_DYNAMIC_DISPATCH(SamplePoints)(volume, x, y, z, count, out);
}

int firstAtOrAbove(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
                   float step, int first, int count, float level, const std::uint8_t* cell_mask) {
  return HWY_DYNAMIC_DISPATCH(FirstAtOrAbove)(volume, origin, direction, t0, j, step, first, count, level, cell_mask);
}

int reduceRun(const SimdVolume& volume, const float origin[3], const float direction[3], float t0, float j,
              float step, int first, int count, float stop_lo, float stop_hi, float* lo, float* hi, double* sum,
              int* skipped) {
  return HWY_DYNAMIC_DISPATCH(ReduceRun)(volume, origin, direction, t0, j, step, first, count, stop_lo, stop_hi, lo,
                                         hi, sum, skipped);
}

int compositeRun(const SimdVolume& volume, const SimdComposite& terms, const float origin[3], const float direction[3],
                 const float world_origin[3], const float world_direction[3], float t0, float j, float step, int first,
                 int count, float stop_transmittance, float color[3], float* transmittance) {
  const SampleRange range{first, first + count};
  CompositeJob job;
  job.origin = origin, job.direction = direction, job.world_origin = world_origin, job.world_direction = world_direction;
  job.t0 = t0, job.j = j;
  job.ranges = &range, job.range_count = 1, job.color = color, job.transmittance = transmittance;
  compositeRays(volume, terms, step, stop_transmittance, &job, 1);
  return job.used;
}

void compositeRays(const SimdVolume& volume, const SimdComposite& terms, float step, float stop_transmittance,
                   CompositeJob* jobs, int job_count) {
  HWY_DYNAMIC_DISPATCH(CompositeRays)(volume, terms, step, stop_transmittance, jobs, job_count);
}

void shadeHits(const SimdComposite& terms, const RayBatch& world_rays, const float* t_hit, const float* dx,
               const float* dy, const float* dz, int count, float* red, float* green, float* blue) {
  HWY_DYNAMIC_DISPATCH(ShadeHits)(terms, world_rays, t_hit, dx, dy, dz, count, red, green, blue);
}

void walkBricks(const float* keys, int key_shift, bool negate, BrickWalk& walk, int count) {
  VOXRAY_CHECK(count >= 0 && count <= BrickWalk::kLanes);
  HWY_DYNAMIC_DISPATCH(WalkBricks)(keys, key_shift, negate, walk, count);
  walk.started = true;
}

void primaryRays(const RenderParams& params, int x0, int y, int count, PrimaryRays& rays) {
  VOXRAY_CHECK(count >= 0 && count <= kPrimaryRayBatch);
  HWY_DYNAMIC_DISPATCH(MakePrimaryRays)(params, x0, y, count, rays);
}

const char* simdTargetName() { return HWY_DYNAMIC_DISPATCH(TargetName)(); }

bool simdPrefersPlainLoads() {
#if defined(__x86_64__) || defined(__i386__)
  // Measured on an AMD EPYC (Zen 5): docs/RENDERING.md. Intel's AVX-512 gathers are not.
  return HWY_DYNAMIC_DISPATCH(FloatLanes)() == 16 && __builtin_cpu_is("amd");
#else
  return false;
#endif
}

namespace {
// Dispatches to `targets` alone (0: every supported one again).
void dispatchTo(std::int64_t targets) {
  hwy::SetSupportedTargetsForTest(targets);
  hwy::GetChosenTarget().Update(hwy::SupportedTargets());
}
// The targets compiled that the processor supports, best first, whichever one is forced now
// (while one is, Highway reports that one alone).
std::vector<std::int64_t> compiledAndSupportedTargets() {
  const std::int64_t now = hwy::SupportedTargets();
  hwy::SetSupportedTargetsForTest(0);
  std::vector<std::int64_t> targets = hwy::SupportedAndGeneratedTargets();
  hwy::SetSupportedTargetsForTest(now);
  return targets;
}
}  // namespace

void forEachSimdTarget(const std::function<void(const char* target)>& body) {
  for (std::int64_t target : compiledAndSupportedTargets()) {
    dispatchTo(target);
    body(hwy::TargetName(target));
  }
  dispatchTo(0);
}

bool forceSimdTarget(const std::string& name) {
  if (name.empty()) {
    dispatchTo(0);
    return true;
  }
  for (std::int64_t target : compiledAndSupportedTargets())
    if (name == hwy::TargetName(target)) {
      dispatchTo(target);
      return true;
    }
  return false;
}

std::vector<std::string> simdTargetNames() {
  std::vector<std::string> names;
  for (std::int64_t target : compiledAndSupportedTargets()) names.emplace_back(hwy::TargetName(target));
  return names;
}

}  // namespace voxray
#endif
