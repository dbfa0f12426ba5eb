// TIFF stacks (.tif, read through libtiff; OME-XML through pugixml): the input is the file.
// Classic and BigTIFF, strips and tiles, every compression Debian's libtiff decodes, the
// ImageJ and OME descriptions.
#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const auto path = writeInput("input.tif", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(path); });
  return 0;
}
