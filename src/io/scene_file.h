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

// Replaces a `preset` TF by the preset file's contents and reads a LUT image into
// tf.lut_pixels. Throws Error naming the preset or image file.
void resolveTransferFunction(TransferFunctionDesc& tf);

// Writes the scene as pretty JSON, atomically (temporary file, then rename).
void saveScene(const Scene& scene, const std::filesystem::path& path);

}  // namespace voxray
