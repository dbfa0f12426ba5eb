// Picks the loader for a path: a raw layout when one is given, else DICOM (a folder of
// DICOM files without index.json, a .dcm file, a file with the DICM preamble), else a
// vtk.js folder (index.json), else the file extension. Every loader throws
// voxray::Error("PATH: problem").
#include "io/load_volume.h"

#include "core/error.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

constexpr const char* kSupported =
    "supported formats: .nii/.nii.gz (NIfTI), .nrrd/.nhdr (NRRD), .mhd/.mha (MetaImage), .vtk (legacy VTK "
    "structured points), .tif/.tiff (TIFF stack, OME-TIFF), a vtk.js dataset folder (index.json), a DICOM series "
    "folder or .dcm file, or headerless raw with a raw layout";

}  // namespace

Volume loadVolume(const std::filesystem::path& path, const std::optional<RawLayout>& raw) {
  return loadVolume(VolumeDesc{path, raw, {}});
}

bool readsAsDicom(const VolumeDesc& desc) {
  std::error_code ec;
  const bool vtkjs = std::filesystem::is_directory(desc.path, ec) && std::filesystem::exists(desc.path / "index.json", ec);
  return !desc.raw && !vtkjs && isDicom(desc.path);
}

Volume loadVolume(const VolumeDesc& desc) {
  const std::filesystem::path& path = desc.path;
  const std::optional<RawLayout>& raw = desc.raw;
  const std::string file = path.string();
  std::error_code ec;
  if (!std::filesystem::exists(path, ec)) throw fileError(file, "no such file");

  const bool dicom = readsAsDicom(desc);
  if (!desc.series.empty() && !dicom)
    throw fileError(file, "is not DICOM input, so volume.series ('" + desc.series + "') has nothing to pick");

  Volume volume;
  const std::string name = io::toLower(path.filename().string());
  auto endsWith = [&](const std::string& suffix) {
    return name.size() >= suffix.size() && name.compare(name.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  if (raw) {
    volume = loadRaw(path, *raw);
  } else if (dicom) {
    volume = loadDicom(path, desc.series);
  } else if (std::filesystem::is_directory(path, ec)) {
    if (!std::filesystem::exists(path / "index.json", ec))
      throw fileError(file, "is a folder without index.json (not a vtk.js dataset) and without DICOM files; " +
                                std::string(kSupported));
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
