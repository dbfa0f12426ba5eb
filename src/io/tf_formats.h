#pragma once
// Transfer functions in and out: voxray presets, ParaView colour-map JSON, 3D Slicer
// presets.xml and .vp.json, ImageVis3D .1dt (docs/FORMATS.md says what each maps to).
// What voxray cannot use is not dropped silently: it comes back as one warning line each.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>

#include "core/scene.h"

namespace voxray {

enum class TfFormat { voxray, paraview, slicer_xml, slicer_json, imagevis_1dt };

struct TfFileContents {
  TransferFunctionDesc tf;            // never `preset` or `file`
  std::vector<std::string> warnings;  // "FILE: what is not used", one line each
  std::string description;            // a voxray preset's "description"
};

// The format of `file`: by extension (.1dt, .xml), and for .json by its top-level keys.
// Throws Error naming the file when it is none of the formats.
TfFormat transferFunctionFormat(const std::filesystem::path& file);

// Reads the TF called `name` from `file`; "" takes the file's only TF (a file that holds
// several asks for a name and lists them). `range` (the scene's tf.range) is the span a
// .1dt table's entries cover; without it they cover [0, N - 1]. Throws Error "FILE: problem".
TfFileContents readTransferFunctionFile(const std::filesystem::path& file, const std::string& name,
                                        std::optional<glm::dvec2> range = std::nullopt);

// Names of the TFs a ParaView JSON or Slicer presets.xml holds (empty where TFs have no names).
std::vector<std::string> transferFunctionNames(const std::filesystem::path& file);

// Writes a resolved TF (not `preset` or `file`; window/level carried out) as ParaView JSON
// (`.json`) or an ImageVis3D table (`.1dt`), chosen by the extension, atomically. Points go
// out point for point (JSON); a LUT or bands, and every .1dt, are the baked table sampled at
// `samples` evenly spaced values over the TF's range. Throws Error naming the file.
void writeTransferFunctionFile(const TransferFunctionDesc& tf, glm::dvec2 data_range,
                               const std::filesystem::path& file, const std::string& name = "voxray",
                               int samples = 256);

}  // namespace voxray
