// Legacy VTK structured points (.vtk): the input is the file.
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const auto path = writeInput("input.vtk", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
