#pragma once
// Turning what the user names on the command line into a Scene: a scene .json, or a
// volume file / folder (then every key takes its default), plus --set assignments.
// Also resolves the parts of a scene that live in other files: presets and LUT images.
#include <filesystem>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/scene.h"

namespace voxray {

bool isSceneFile(const std::filesystem::path& input);

// Reads INPUT (scene or volume) and applies `settings` ("KEY=VALUE"). Throws Error.
Scene loadScene(const std::filesystem::path& input, const std::vector<std::string>& settings);

// Folders searched for presets, in order: $VOXRAY_PRESETS, the source tree's presets/.
std::vector<std::filesystem::path> presetDirs();
// Names of the presets found (file names without .json).
std::vector<std::string> presetNames();

struct PresetInfo {
  std::string name, description;
  std::filesystem::path file;
};
// Every preset presetNames() finds, with its file and "description". A file that does not
// read as a voxray preset is left out, with a line naming it added to `skipped`.
std::vector<PresetInfo> listPresets(std::vector<std::string>* skipped = nullptr);

// Replaces a `preset` or `file` TF by the file's contents (a range, unit distance or
// window/level given in the scene overrides the file's) and reads a LUT image into
// tf.lut_pixels. What the file holds that voxray cannot use is appended to `warnings`
// ("FILE: ...", one line each). Throws Error naming the preset, TF or image file.
void resolveTransferFunction(TransferFunctionDesc& tf, std::vector<std::string>* warnings = nullptr);

// Writes the scene as pretty JSON, atomically (temporary file, then rename).
void saveScene(const Scene& scene, const std::filesystem::path& path);

// Reads a JSON file; Error "FILE: invalid JSON: ... at line L, column C".
nlohmann::json readJsonFile(const std::filesystem::path& path);
// Writes `text` to `path` through a temporary file and a rename, so that a failure leaves
// no half-written file.
void writeTextFileAtomic(const std::filesystem::path& path, const std::string& text);

}  // namespace voxray
