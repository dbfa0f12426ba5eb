// Compiled once per SIMD target by Highway's foreach_target.h; see simd_sampler.h.
#undef HWY_TARGET_INCLUDE
#define HWY_TARGET_INCLUDE "cpu/simd_sampler.cpp"
#include <hwy/foreach_target.h>  // IWYU pragma: keep

#include <hwy/highway.h>

#include "cpu/simd_sampler.h"

HWY_BEFORE_NAMESPACE();
namespace voxray {
namespace HWY_NAMESPACE {
namespace hn = hwy::HWY_NAMESPACE;

// Voxel values at byte offsets `offset` as floats. Gathers have 32-bit lanes, so 8- and
// 16-bit voxels come from the 32-bit word that ends at the voxel (or starts at byte 0
// for the first voxels), shifted per lane: no read ever leaves the volume's data.
template <class DF, class VI>
HWY_INLINE hn::Vec<DF> Fetch(DF df, const SimdVolume& v, int size, VI offset) {
  const hn::RebindToSigned<DF> di;
  const hn::RebindToUnsigned<DF> du;
  const auto* base = reinterpret_cast<const int32_t*>(v.data);
  if (size == 4) return hn::BitCast(df, hn::GatherOffset(di, base, offset));  // float32
  auto start = hn::Max(hn::Add(offset, hn::Set(di, size - 4)), hn::Zero(di));
  auto shift = hn::BitCast(du, hn::ShiftLeft<3>(hn::Sub(offset, start)));
  auto word = hn::BitCast(du, hn::GatherOffset(di, base, start)) >> shift;
  if (size == 1) return hn::ConvertTo(df, hn::BitCast(di, hn::And(word, hn::Set(du, 0xFFu))));
  auto low = hn::BitCast(di, hn::ShiftLeft<16>(word));  // the 16 bits at the top
  return hn::ConvertTo(df, v.type == ScalarType::i16 ? hn::ShiftRight<16>(low)
                                                     : hn::BitCast(di, hn::ShiftRight<16>(hn::BitCast(du, low))));
}

template <class DF, class V>
HWY_INLINE V Lerp(DF, V a, V b, V t) {
  return hn::Add(a, hn::Mul(hn::Sub(b, a), t));  // a + (b - a) * t, as the scalar lerp
}

void SampleRun(const SimdVolume& v, const float* origin, const float* direction, float t0, float j, float step,
               int first, int count, float* HWY_RESTRICT out) {
  const hn::ScalableTag<float> df;
  const hn::RebindToSigned<decltype(df)> di;
  const int lanes = int(hn::Lanes(df));
  const int size = v.type == ScalarType::u8 ? 1 : (v.type == ScalarType::f32 ? 4 : 2);
  const auto zero = hn::Zero(df);
  const auto o_x = hn::Set(df, origin[0]), o_y = hn::Set(df, origin[1]), o_z = hn::Set(df, origin[2]);
  const auto d_x = hn::Set(df, direction[0]), d_y = hn::Set(df, direction[1]), d_z = hn::Set(df, direction[2]);
  const auto max_x = hn::Set(df, v.max[0]), max_y = hn::Set(df, v.max[1]), max_z = hn::Set(df, v.max[2]);
  const auto lo_x = hn::Set(di, v.lower_max[0]), lo_y = hn::Set(di, v.lower_max[1]), lo_z = hn::Set(di, v.lower_max[2]);
  const auto sy = hn::Set(di, v.stride_y), sz = hn::Set(di, v.stride_z), bytes = hn::Set(di, size);
  const auto ox = hn::Set(di, v.dx * size), oy = hn::Set(di, v.dy * size), oz = hn::Set(di, v.dz * size);
  alignas(64) float buffer[kSimdRunMax + 16];
  for (int i = 0; i < count; i += lanes) {
    auto k = hn::ConvertTo(df, hn::Add(hn::Iota(di, 0), hn::Set(di, first + i)));
    auto t = hn::Add(hn::Set(df, t0), hn::Mul(hn::Add(k, hn::Set(df, j)), hn::Set(df, step)));
    auto px = hn::Min(hn::Max(hn::Add(o_x, hn::Mul(t, d_x)), zero), max_x);
    auto py = hn::Min(hn::Max(hn::Add(o_y, hn::Mul(t, d_y)), zero), max_y);
    auto pz = hn::Min(hn::Max(hn::Add(o_z, hn::Mul(t, d_z)), zero), max_z);
    auto ix = hn::Min(hn::ConvertTo(di, px), lo_x), iy = hn::Min(hn::ConvertTo(di, py), lo_y),
         iz = hn::Min(hn::ConvertTo(di, pz), lo_z);
    auto fx = hn::Sub(px, hn::ConvertTo(df, ix)), fy = hn::Sub(py, hn::ConvertTo(df, iy)),
         fz = hn::Sub(pz, hn::ConvertTo(df, iz));
    auto b = hn::Mul(hn::Add(ix, hn::Add(hn::Mul(iy, sy), hn::Mul(iz, sz))), bytes);
    auto c00 = Lerp(df, Fetch(df, v, size, b), Fetch(df, v, size, hn::Add(b, ox)), fx);
    auto c10 = Lerp(df, Fetch(df, v, size, hn::Add(b, oy)), Fetch(df, v, size, hn::Add(b, hn::Add(oy, ox))), fx);
    auto c01 = Lerp(df, Fetch(df, v, size, hn::Add(b, oz)), Fetch(df, v, size, hn::Add(b, hn::Add(oz, ox))), fx);
    auto c11 = Lerp(df, Fetch(df, v, size, hn::Add(b, hn::Add(oz, oy))), Fetch(df, v, size, hn::Add(b, hn::Add(oz, hn::Add(oy, ox)))), fx);
    auto value = Lerp(df, Lerp(df, c00, c10, fy), Lerp(df, c01, c11, fy), fz);
    hn::Store(value, df, buffer + i);
  }
  for (int i = 0; i < count; ++i) out[i] = buffer[i];
}

const char* TargetName() { return hwy::TargetName(HWY_TARGET); }

}  // namespace HWY_NAMESPACE
}  // namespace voxray
HWY_AFTER_NAMESPACE();

#if HWY_ONCE
namespace voxray {

HWY_EXPORT(SampleRun);
HWY_EXPORT(TargetName);

bool simdSupports(const Volume& volume) {
  bool type_ok = volume.type == ScalarType::u8 || volume.type == ScalarType::u16 || volume.type == ScalarType::i16 ||
                 volume.type == ScalarType::f32;
  // 32-bit byte offsets, and at least one 32-bit word of data for the gathers.
  return type_ok && volume.byteCount() < (std::size_t(1) << 31) && volume.byteCount() >= 4;
}

SimdVolume makeSimdVolume(const Volume& volume) {
  SimdVolume v;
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

const char* simdTargetName() { return HWY_DYNAMIC_DISPATCH(TargetName)(); }

}  // namespace voxray
#endif
