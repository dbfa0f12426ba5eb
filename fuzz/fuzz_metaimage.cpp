// MetaImage: the input is a .mha (header and, with ElementDataFile = LOCAL, the voxels).
// A header naming a separate data file finds data.raw (4 KiB of a ramp) beside it, so the
// detached path is reached too.
#include <vector>

#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  static const bool ready = [] {
    std::vector<std::uint8_t> ramp(4096);
    for (std::size_t i = 0; i < ramp.size(); ++i) ramp[i] = std::uint8_t(i * 7);
    writeFile(scratchDir() / "data.raw", ramp.data(), ramp.size());
    return true;
  }();
  (void)ready;
  const auto path = writeInput("input.mha", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
