// Headerless raw: the first 12 bytes of the input choose the layout (three dims of 1..256,
// the type, the byte order, an offset of 0..255 and the spacing), the rest is the file.
#include <array>

#include "core/raw_layout.h"
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  if (size < 12) return 0;
  static constexpr std::array<voxray::ScalarType, 8> kTypes = {
      voxray::ScalarType::u8,  voxray::ScalarType::i8,  voxray::ScalarType::u16, voxray::ScalarType::i16,
      voxray::ScalarType::u32, voxray::ScalarType::i32, voxray::ScalarType::f32, voxray::ScalarType::f64};
  voxray::RawLayout layout;
  for (int a = 0; a < 3; ++a) layout.dims[a] = std::int64_t(data[a]) + 1;
  layout.type = kTypes[data[3] % kTypes.size()];
  layout.big_endian = data[4] & 1;
  layout.offset = data[5];
  // Spacing: 0 and negative values included, so that validation meets them.
  for (int a = 0; a < 3; ++a) layout.spacing[a] = (double(std::int8_t(data[6 + 2 * a])) + data[7 + 2 * a] / 256.0) / 8.0;
  const auto path = writeInput("input.raw", data + 12, size - 12);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path, layout); });
  return 0;
}
