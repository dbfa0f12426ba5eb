// Scene files and --set: the input up to its first NUL byte is scene.json, each further
// NUL-separated piece is one `--set KEY=VALUE`. The scene goes through loadScene (readJsonFile,
// applySetting, sceneFromJson), resolveTransferFunction (presets, TF files, the LUT PNG:
// examples/ct-lut.png is copied beside the scene) and, with a fixed 4 x 4 x 4 volume, through
// what a renderer does next: the baked TF, its opacity correction and the render parameters.
#include <string>
#include <vector>

#include "core/render_params.h"
#include "core/transfer_function.h"
#include "core/volume.h"
#include "fuzz_support.h"
#include "io/scene_file.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  static const bool ready = [] {
    std::filesystem::copy_file(VOXRAY_SOURCE_DIR "/examples/ct-lut.png", scratchDir() / "ct-lut.png",
                               std::filesystem::copy_options::overwrite_existing);
    return true;
  }();
  (void)ready;
  const std::string input(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> pieces;
  for (std::size_t start = 0;;) {
    const std::size_t nul = input.find('\0', start);
    pieces.push_back(input.substr(start, nul == std::string::npos ? std::string::npos : nul - start));
    if (nul == std::string::npos) break;
    start = nul + 1;
  }
  const auto path = writeFile(scratchDir() / "scene.json", pieces[0].data(), pieces[0].size());
  const std::vector<std::string> settings(pieces.begin() + 1, pieces.end());

  static const voxray::Volume volume = [] {
    voxray::Volume v;
    v.dims = {4, 4, 4};
    std::vector<std::byte> bytes(64);
    for (std::size_t i = 0; i < bytes.size(); ++i) bytes[i] = std::byte(i * 4);
    v.data = voxray::VoxelStorage(std::move(bytes));
    voxray::computeRange(v);
    voxray::validateVolume(v);
    return v;
  }();
  expectOnlyVoxrayErrors([&] {
    voxray::Scene scene = voxray::loadScene(path, settings);
    voxray::resolveTransferFunction(scene.tf);
    const voxray::TransferTable table = voxray::bakeTransferFunction(scene.tf, volume.range);
    const voxray::RenderParams params = voxray::makeRenderParams(scene, volume);
    (void)voxray::opacityCorrected(table, params.dims.w, params.tfRange.w);
  });
  return 0;
}
