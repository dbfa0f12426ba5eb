#pragma once
// Reads a volume from a file or folder, picking the loader by extension / content.
//
// Every loader returns the voxels in their native type (or float32 where a rescale
// slope/intercept other than 1/0 applies), with spacing, origin, direction and range
// set, and throws voxray::Error with a one-line message "PATH: problem" on bad input.
#include <filesystem>
#include <optional>

#include "core/raw_layout.h"
#include "core/volume.h"

namespace voxray {

// `raw`, when given, makes the file be read as headerless raw with that layout.
Volume loadVolume(const std::filesystem::path& path, const std::optional<RawLayout>& raw = std::nullopt);

// The individual loaders (load_volume.cpp dispatches to them).
Volume loadNifti(const std::filesystem::path& path);
Volume loadNrrd(const std::filesystem::path& path);
Volume loadMetaImage(const std::filesystem::path& path);
Volume loadVtkLegacy(const std::filesystem::path& path);
Volume loadVtkJs(const std::filesystem::path& folder);
Volume loadTiff(const std::filesystem::path& path);  // TIFF stack or OME-TIFF: one page per z slice
Volume loadRaw(const std::filesystem::path& path, const RawLayout& layout);

}  // namespace voxray
