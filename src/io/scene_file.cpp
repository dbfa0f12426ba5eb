#include "io/scene_file.h"

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <map>
#include <sstream>

#include "core/error.h"
#include "io/image_io.h"
#include "io/png_io.h"
#include "io/tf_formats.h"

namespace voxray {

using nlohmann::json;

json readJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw fileError(path.string(), "cannot open");
  std::stringstream text;
  text << in.rdbuf();
  try {
    return json::parse(text.str());
  } catch (const json::exception& e) {
    // A syntax error (nlohmann's message says where: "at line L, column C"), or a number
    // outside double's range ("number overflow parsing '9e949'", out_of_range 406).
    std::string what = e.what();
    auto pos = what.find("parse error");
    if (pos == std::string::npos) pos = what.find("number overflow");
    throw fileError(path.string(), "invalid JSON: " + (pos == std::string::npos ? what : what.substr(pos)));
  }
}

// The images' temporary-file-and-rename (io/image_io.h), so that a scene or TF file is
// never left half written either.
void writeTextFileAtomic(const std::filesystem::path& path, const std::string& text) {
  writeStreamAtomic(path, "file", [&](std::FILE* f) { return std::fwrite(text.data(), 1, text.size(), f) == text.size(); });
}

bool isSceneFile(const std::filesystem::path& input) { return input.extension() == ".json" && input.filename() != "index.json"; }

Scene loadScene(const std::filesystem::path& input, const std::vector<std::string>& settings) {
  std::error_code ec;
  if (!std::filesystem::exists(input, ec)) throw fileError(input.string(), "no such file or folder");
  json root;
  std::filesystem::path base_dir;
  if (isSceneFile(input)) {
    root = readJsonFile(input);
    base_dir = input.parent_path();
  } else {
    root["volume"]["path"] = std::filesystem::absolute(input).lexically_normal().string();
  }
  for (const std::string& s : settings) applySetting(root, s);
  Scene scene = sceneFromJson(root, input.string(), base_dir);
  if (scene.volume.path.empty()) throw fileError(input.string(), "scene key 'volume.path' is required");
  return scene;
}

std::vector<std::filesystem::path> presetDirs() {
  std::vector<std::filesystem::path> dirs;
  if (const char* env = std::getenv("VOXRAY_PRESETS"); env && *env) dirs.emplace_back(env);
  dirs.emplace_back(VOXRAY_PRESET_DIR);
  return dirs;
}

namespace {

// Each preset's name and file, in name order, from one pass over the preset folders: where
// two folders hold a name, the first folder's (VOXRAY_PRESETS) file is the one.
std::map<std::string, std::filesystem::path> presetFiles() {
  std::map<std::string, std::filesystem::path> files;
  for (const auto& dir : presetDirs()) {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec))
      if (entry.path().extension() == ".json") files.emplace(entry.path().stem().string(), entry.path());
  }
  return files;
}

// A preset is a name, not a path: only a name that a preset folder lists is looked up, so a
// name with '/' or '..' in it, or longer than a file name may be (which made
// std::filesystem::exists throw), is refused with the list of names and never reaches the
// file system.
std::filesystem::path findPreset(const std::string& name) {
  const std::map<std::string, std::filesystem::path> files = presetFiles();
  if (auto found = files.find(name); found != files.end()) return found->second;
  std::string known;
  for (const auto& [n, file] : files) known += (known.empty() ? "" : ", ") + n;
  throw Error("scene key 'tf.preset': no preset named '" + name + "' (known: " + known + ")");
}

}  // namespace

std::vector<std::string> presetNames() {
  std::vector<std::string> names;
  for (const auto& [name, file] : presetFiles()) names.push_back(name);
  return names;
}

std::vector<PresetInfo> listPresets(std::vector<std::string>* skipped) {
  std::vector<PresetInfo> out;
  for (const auto& [name, file] : presetFiles()) {
    try {
      // The same test as tf.preset makes, so that every listed preset can be used.
      if (transferFunctionFormat(file) != TfFormat::voxray)
        throw fileError(file.string(), "not a voxray preset (an object with a 'tf' key)");
      out.push_back({name, readTransferFunctionFile(file, "").description, file});
    } catch (const Error& e) {
      if (skipped) skipped->push_back(std::string(e.what()) + "; preset '" + name + "' left out");
    }
  }
  return out;
}

void resolveTransferFunction(TransferFunctionDesc& tf, std::vector<std::string>* warnings) {
  if (tf.type == TfType::preset || tf.type == TfType::file) {
    const bool preset = tf.type == TfType::preset;
    std::filesystem::path file = preset ? findPreset(tf.preset) : tf.file;
    if (preset && transferFunctionFormat(file) != TfFormat::voxray)
      throw fileError(file.string(), "a preset file must hold an object with a 'tf' key");
    TfFileContents loaded = readTransferFunctionFile(file, preset ? "" : tf.name, tf.range);
    if (warnings) warnings->insert(warnings->end(), loaded.warnings.begin(), loaded.warnings.end());
    // What the scene gives overrides the file's.
    if (tf.range) loaded.tf.range = tf.range;
    if (tf.unit_distance) loaded.tf.unit_distance = tf.unit_distance;
    if (tf.window) {
      loaded.tf.window = tf.window;
      loaded.tf.level = tf.level;
    }
    tf = loaded.tf;
  }
  if (tf.type == TfType::lut) {
    Rgba8Image image = readPng(tf.lut);
    tf.lut_pixels.clear();
    for (int x = 0; x < image.width; ++x) {
      const std::uint8_t* p = &image.rgba[std::size_t(x) * 4];
      tf.lut_pixels.push_back(glm::dvec4(p[0], p[1], p[2], p[3]) / 255.0);
    }
  }
}

void saveScene(const Scene& scene, const std::filesystem::path& path) {
  std::filesystem::path dir = path.parent_path();
  json j = sceneToJson(scene, std::filesystem::absolute(dir.empty() ? "." : dir).lexically_normal());
  writeTextFileAtomic(path, j.dump(2) + "\n");
}

}  // namespace voxray
