#include "io/scene_file.h"

#include <algorithm>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include "core/error.h"
#include "io/png_io.h"

namespace voxray {

using nlohmann::json;

namespace {

json readJsonFile(const std::filesystem::path& path) {
  std::ifstream in(path);
  if (!in) throw fileError(path.string(), "cannot open");
  std::stringstream text;
  text << in.rdbuf();
  try {
    return json::parse(text.str());
  } catch (const json::parse_error& e) {
    // nlohmann's message already says where ("at line L, column C").
    std::string what = e.what();
    auto pos = what.find("parse error");
    throw fileError(path.string(), "invalid JSON: " + (pos == std::string::npos ? what : what.substr(pos)));
  }
}

}  // namespace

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

std::vector<std::string> presetNames() {
  std::vector<std::string> names;
  for (const auto& dir : presetDirs()) {
    std::error_code ec;
    for (const auto& entry : std::filesystem::directory_iterator(dir, ec))
      if (entry.path().extension() == ".json") names.push_back(entry.path().stem().string());
  }
  std::sort(names.begin(), names.end());
  names.erase(std::unique(names.begin(), names.end()), names.end());
  return names;
}

void resolveTransferFunction(TransferFunctionDesc& tf) {
  if (tf.type == TfType::preset) {
    std::filesystem::path file;
    for (const auto& dir : presetDirs())
      if (std::filesystem::exists(dir / (tf.preset + ".json"))) {
        file = dir / (tf.preset + ".json");
        break;
      }
    if (file.empty()) {
      std::string known;
      for (const auto& n : presetNames()) known += (known.empty() ? "" : ", ") + n;
      throw Error("scene key 'tf.preset': no preset named '" + tf.preset + "' (known: " + known + ")");
    }
    json preset = readJsonFile(file);
    if (!preset.is_object() || !preset.contains("tf"))
      throw fileError(file.string(), "a preset file must hold an object with a 'tf' key");
    json wrapper = {{"volume", {{"path", "unused"}}}, {"tf", preset.at("tf")}};
    TransferFunctionDesc loaded = sceneFromJson(wrapper, file.string(), file.parent_path()).tf;
    if (loaded.type == TfType::preset) throw fileError(file.string(), "a preset may not name another preset");
    // A range given in the scene overrides the preset's.
    if (tf.range) loaded.range = tf.range;
    if (tf.unit_distance) loaded.unit_distance = tf.unit_distance;
    tf = loaded;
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
  std::filesystem::path tmp = path;
  tmp += ".tmp";
  {
    std::ofstream out(tmp);
    if (!out) throw fileError(path.string(), "cannot write");
    out << j.dump(2) << "\n";
    if (!out.flush()) throw fileError(path.string(), "writing failed");
  }
  std::error_code ec;
  std::filesystem::rename(tmp, path, ec);
  if (ec) throw fileError(path.string(), "cannot move the scene into place: " + ec.message());
}

}  // namespace voxray
