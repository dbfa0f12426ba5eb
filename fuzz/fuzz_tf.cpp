// Transfer-function files (src/io/tf_formats): the input is written as tf.json (voxray
// preset, ParaView JSON or Slicer .vp.json, chosen by the keys), tf.xml (Slicer presets.xml)
// and tf.1dt (ImageVis3D), and each is read with and without a range, its names listed. A TF
// that reads is baked and written back as ParaView JSON and .1dt; voxray must read what it
// wrote, so an Error there is a finding too.
#include <cstdio>

#include "core/transfer_function.h"
#include "fuzz_support.h"
#include "io/tf_formats.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  for (const char* name : {"tf.json", "tf.xml", "tf.1dt"}) {
    const auto path = writeInput(name, data, size);
    expectOnlyVoxrayErrors([&] { (void)voxray::transferFunctionNames(path); });
    for (bool withRange : {false, true}) {
      std::optional<voxray::TfFileContents> read;
      expectOnlyVoxrayErrors([&] {
        read = voxray::readTransferFunctionFile(path, "", withRange ? std::optional(glm::dvec2(-100, 300)) : std::nullopt);
      });
      if (!read) continue;
      const glm::dvec2 dataRange(0, 255);
      const voxray::TransferFunctionDesc tf = voxray::applyWindowLevel(read->tf, dataRange);
      (void)voxray::bakeTransferFunction(tf, dataRange);
      for (const char* out : {"out.json", "out.1dt"}) {
        const auto outPath = scratchDir() / out;
        try {
          voxray::writeTransferFunctionFile(tf, dataRange, outPath);
          (void)voxray::readTransferFunctionFile(outPath, "", dataRange);
        } catch (const voxray::Error& e) {
          std::fprintf(stderr, "fuzz_tf: voxray cannot read the TF it wrote: %s\n", e.what());
          std::abort();
        }
      }
    }
  }
  return 0;
}
