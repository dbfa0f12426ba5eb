// NIfTI-1/2 (.nii, .nii.gz through nifti2/znz): the input is the file; gzip input
// (1f 8b) is named .nii.gz, anything else .nii.
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const bool gz = startsWith(data, size, "\x1f\x8b");
  const auto path = writeInput(gz ? "input.nii.gz" : "input.nii", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
