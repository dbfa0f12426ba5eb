// NRRD with an attached header (.nrrd, teem's nrrdLoad): the input is the file. Run with
// -detect_leaks=0: Debian's teem 1.12 leaks about 56 KB in its gzip reader per gzip load
// (docs/FORMATS.md), which LeakSanitizer would report on the first gzip input.
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const auto path = writeInput("input.nrrd", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
