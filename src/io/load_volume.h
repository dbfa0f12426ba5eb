#pragma once
// Reads a volume from a file or folder, picking the loader by extension / content.
//
// Every loader returns the voxels in their native type (or float32 where a rescale
// slope/intercept other than 1/0 applies), with spacing, origin, direction and range
// set, and throws voxray::Error with a one-line message "PATH: problem" on bad input.
#include <cstddef>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include "core/raw_layout.h"
#include "core/scene.h"
#include "core/volume.h"

namespace voxray {

// `raw`, when given, makes the file be read as headerless raw with that layout.
Volume loadVolume(const std::filesystem::path& path, const std::optional<RawLayout>& raw = std::nullopt);
// The scene's volume: its path, raw layout and DICOM series (volume.series).
Volume loadVolume(const VolumeDesc& desc);

// The individual loaders (load_volume.cpp dispatches to them).
Volume loadNifti(const std::filesystem::path& path);
Volume loadNrrd(const std::filesystem::path& path);
Volume loadMetaImage(const std::filesystem::path& path);
Volume loadVtkLegacy(const std::filesystem::path& path);
Volume loadVtkJs(const std::filesystem::path& folder);
Volume loadTiff(const std::filesystem::path& path);  // TIFF stack or OME-TIFF: one page per z slice
Volume loadRaw(const std::filesystem::path& path, const RawLayout& layout);

// DICOM (src/io/dicom_loader.cpp): a folder holding one or more series, or one file.
// `seriesUid` picks a series by its SeriesInstanceUID; empty picks the largest.
Volume loadDicom(const std::filesystem::path& path, const std::string& seriesUid = {});

struct DicomSeriesInfo {
  std::string uid, description, modality;
  std::array<std::int64_t, 3> dims{0, 0, 0};  // Columns, Rows, slices (frames)
  std::size_t files = 0;
};
// The image series of a DICOM folder (or file), largest first: the first one is what
// loadDicom opens by default. Throws when there is none.
std::vector<DicomSeriesInfo> listDicomSeries(const std::filesystem::path& path);
// A *.dcm / *.dicom file or one with the DICM preamble, or a folder holding one.
bool isDicom(const std::filesystem::path& path);
// Whether loadVolume(desc) reads DICOM: no raw layout, not a vtk.js folder (index.json), and
// isDicom.
bool readsAsDicom(const VolumeDesc& desc);

}  // namespace voxray
