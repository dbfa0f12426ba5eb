// Picks the loader for a path: a raw layout when one is given, else the file extension,
// else a vtk.js folder (index.json). Every loader throws voxray::Error("PATH: problem").
#include "io/load_volume.h"

#include "core/error.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

constexpr const char* kSupported =
    "supported formats: .nii/.nii.gz (NIfTI), .nrrd/.nhdr (NRRD), .mhd/.mha (MetaImage), .vtk (legacy VTK "
    "structured points), .tif/.tiff (TIFF stack, OME-TIFF), a vtk.js dataset folder (index.json), or headerless raw with a raw layout";

}  // namespace

Volume loadVolume(const std::filesystem::path& path, const std::optional<RawLayout>& raw) {
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw fileError(file, "no such file");

  Volume volume;
  const std::string name = io::toLower(path.filename().string());
  auto endsWith = [&](const std::string& suffix) {
    return name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (raw) {
    volume = loadRaw(path, *raw);
  } else if (std::filesystem::is_directory(path, ec)) {
    if (!std::filesystem::exists(path / "index.json", ec))
      throw fileError(file, "is a folder without index.json (not a vtk.js dataset); " + std::string(kSupported));
    volume = loadVtkJs(path);
  } else if (name == "index.json") {
    volume = loadVtkJs(path);
  } else if (endsWith(".nii") || endsWith(".nii.gz")) {
    volume = loadNifti(path);
  } else if (endsWith(".nrrd") || endsWith(".nhdr")) {
    volume = loadNrrd(path);
  } else if (endsWith(".mhd") || endsWith(".mha")) {
    volume = loadMetaImage(path);
  } else if (endsWith(".vtk")) {
    volume = loadVtkLegacy(path);
  } else if (endsWith(".tif") || endsWith(".tiff")) {  // .ome.tif / .ome.tiff too
    volume = loadTiff(path);
  } else {
    throw fileError(file, "unknown volume format; " + std::string(kSupported) +
                              " (for raw data give dims, type, endian, spacing and offset)");
  }
  validateVolume(volume);
  return volume;
}

}  // namespace voxray
