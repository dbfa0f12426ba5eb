// DICOM, one file (.dcm, read through GDCM): the input is the file.
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const auto path = writeInput("input.dcm", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
