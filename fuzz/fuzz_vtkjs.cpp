// vtk.js dataset folder: the input is index.json; the folder's data/ holds two fixed data
// files, "fuzz" (64 raw bytes) and "fuzzgz.gz" (the same bytes gzipped), which the seed
// corpus's index files name as 4 x 4 x 4 Uint8 volumes.
#include <zlib.h>

#include <vector>

#include "fuzz_support.h"
#include "io/load_volume.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace voxray::fuzz;
  static const bool ready = [] {
    std::vector<std::uint8_t> voxels(64);
    for (std::size_t i = 0; i < voxels.size(); ++i) voxels[i] = std::uint8_t(i * 4);
    writeFile(scratchDir() / "ds" / "data" / "fuzz", voxels.data(), voxels.size());
    const std::string gz = (scratchDir() / "ds" / "data" / "fuzzgz.gz").string();
    gzFile f = gzopen(gz.c_str(), "wb");
    if (!f || gzwrite(f, voxels.data(), unsigned(voxels.size())) != int(voxels.size()) || gzclose(f) != Z_OK)
      std::abort();
    return true;
  }();
  (void)ready;
  const auto index = writeInput("ds/index.json", data, size);
  expectOnlyVoxrayErrors([&] { voxray::loadVolume(index.parent_path()); });
  return 0;
}
