// PNG LUT images (readPng, stb_image): the input is the file.
#include "fuzz_support.h"
#include "io/png_io.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  const auto path = writeInput("input.png", data, size);
  expectOnlyVoxrayErrors([&] { voxray::readPng(path); });
  return 0;
}
