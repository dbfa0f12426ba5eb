#pragma once
// What the viewer shows: the scene being edited, the volume it names, and what is derived
// from both (baked TF, histogram, render parameters). GL-free, so that every edit can be
// validated before anything reaches the GPU.
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/render_params.h"
#include "core/scene.h"
#include "core/transfer_function.h"
#include "core/volume.h"

namespace voxray::viewer {

// 256 bins over the volume's data range (the TF editor draws it under the curves).
struct Histogram {
  static constexpr int kBins = 256;
  std::vector<double> counts;  // kBins entries
  double max_count = 0.0;
  glm::dvec2 range{0.0, 1.0};
};
Histogram computeHistogram(const Volume& volume);

// Everything a scene or volume path opens to, built on the CPU before the GPU sees it.
struct LoadedInput {
  std::filesystem::path input;  // what the user opened (scene .json or volume)
  Scene scene;
  Volume volume;
  TransferFunctionDesc resolved_tf;  // presets and LUT images read in
  std::vector<std::string> tf_warnings;  // what the TF file holds that voxray cannot use
  TransferTable table;
  Histogram histogram;
};
// Throws voxray::Error with the loader's one-line message.
LoadedInput loadInput(const std::filesystem::path& input, int width, int height);

class Session {
 public:
  bool hasVolume() const { return volume_.has_value(); }
  const Volume& volume() const { return *volume_; }
  const Scene& scene() const { return scene_; }
  const TransferFunctionDesc& resolvedTf() const { return resolved_tf_; }
  const std::vector<std::string>& tfWarnings() const { return tf_warnings_; }
  const TransferTable& table() const { return table_; }
  const Histogram& histogram() const { return histogram_; }
  const RenderParams& params() const { return params_; }
  const std::filesystem::path& input() const { return input_; }
  const CameraDesc& homeCamera() const { return home_camera_; }
  // Bumps on every accepted change: the renderer restarts its refinement when it moves.
  std::uint64_t revision() const { return revision_; }
  std::uint64_t volumeRevision() const { return volume_revision_; }

  // Takes a freshly loaded input (the caller has uploaded its volume to the GPU).
  void adopt(LoadedInput&& loaded);

  // Applies an edited copy of the scene when it is valid: it must survive
  // sceneToJson -> sceneFromJson (the ranges `voxray render` would enforce), its TF must
  // resolve and bake, and makeRenderParams must accept it; its volume keys must be the
  // adopted ones (another volume comes through loadInput + adopt). Returns false and fills
  // `error` (leaving the session as it was) otherwise. Unchanged scenes cost one compare.
  bool applyEdit(const Scene& edited, std::string& error);

 private:
  std::optional<Volume> volume_;
  Scene scene_;
  nlohmann::json scene_json_;  // sceneToJson(scene_), for cheap change detection
  TransferFunctionDesc resolved_tf_;
  std::vector<std::string> tf_warnings_;
  TransferTable table_;
  Histogram histogram_;
  RenderParams params_{};
  std::filesystem::path input_;
  CameraDesc home_camera_;
  std::uint64_t revision_ = 0, volume_revision_ = 0;
};

// Recently opened files, newest first, kept in $XDG_CONFIG_HOME/voxray/recent.txt
// (or ~/.config/voxray/recent.txt).
class RecentFiles {
 public:
  void load();
  void add(const std::filesystem::path& path, bool persist);
  const std::vector<std::string>& items() const { return items_; }

 private:
  std::vector<std::string> items_;
};

}  // namespace voxray::viewer
