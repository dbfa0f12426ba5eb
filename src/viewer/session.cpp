#include "viewer/session.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>

#include "core/error.h"
#include "io/load_volume.h"
#include "io/scene_file.h"

namespace voxray::viewer {

Histogram computeHistogram(const Volume& volume) {
  Histogram h;
  h.counts.assign(Histogram::kBins, 0.0);
  h.range = volume.range;
  double lo = volume.range[0], hi = volume.range[1];
  double scale = hi > lo ? double(Histogram::kBins) / (hi - lo) : 0.0;
  visitScalarType(volume.type, [&](auto tag) {
    using T = decltype(tag);
    const T* v = volume.voxels<T>();
    const std::int64_t n = volume.voxelCount();
    for (std::int64_t i = 0; i < n; ++i) {
      double x = double(v[i]);
      if (!std::isfinite(x)) continue;
      int bin = std::clamp(int((x - lo) * scale), 0, Histogram::kBins - 1);
      h.counts[std::size_t(bin)] += 1.0;
    }
  });
  h.max_count = *std::max_element(h.counts.begin(), h.counts.end());
  return h;
}

namespace {
// The same lines `voxray render` prints; the TF panel shows them too.
void printWarnings(const std::vector<std::string>& warnings) {
  for (const auto& w : warnings) std::fprintf(stderr, "voxray: warning: %s\n", w.c_str());
}
}  // namespace

LoadedInput loadInput(const std::filesystem::path& input, int width, int height) {
  LoadedInput in;
  in.input = input;
  in.scene = loadScene(input, {});
  if (width > 0 && height > 0) {
    in.scene.image.width = width;
    in.scene.image.height = height;
  }
  in.volume = loadVolume(in.scene.volume);
  in.resolved_tf = in.scene.tf;
  resolveTransferFunction(in.resolved_tf, &in.tf_warnings);
  printWarnings(in.tf_warnings);
  in.table = bakeTransferFunction(in.resolved_tf, in.volume.range);
  makeRenderParams(in.scene, in.volume);  // throws on a camera the marcher cannot use
  in.histogram = computeHistogram(in.volume);
  return in;
}

void Session::adopt(LoadedInput&& loaded) {
  input_ = std::move(loaded.input);
  scene_ = std::move(loaded.scene);
  volume_ = std::move(loaded.volume);
  resolved_tf_ = std::move(loaded.resolved_tf);
  tf_warnings_ = std::move(loaded.tf_warnings);
  table_ = std::move(loaded.table);
  histogram_ = std::move(loaded.histogram);
  home_camera_ = scene_.camera;
  scene_json_ = sceneToJson(scene_, {});
  params_ = makeRenderParams(scene_, *volume_);
  ++revision_;
  ++volume_revision_;
}

bool Session::applyEdit(const Scene& edited, std::string& error) {
  if (!volume_) return false;
  nlohmann::json candidate_json = sceneToJson(edited, {});
  if (candidate_json == scene_json_) return false;
  if (candidate_json["volume"] != scene_json_["volume"]) {
    // The volume keys describe the volume in memory: another one comes from opening a file.
    error = "scene key 'volume' cannot be changed by an edit; open the other volume instead";
    return false;
  }
  try {
    // The round trip enforces exactly the ranges a saved scene must satisfy.
    Scene candidate = sceneFromJson(candidate_json, "edit", {});
    TransferFunctionDesc resolved = resolved_tf_;
    TransferTable table = table_;
    std::vector<std::string> warnings = tf_warnings_;
    const bool tf_changed = candidate_json["tf"] != scene_json_["tf"];
    if (tf_changed) {
      resolved = candidate.tf;
      warnings.clear();
      resolveTransferFunction(resolved, &warnings);
      table = bakeTransferFunction(resolved, volume_->range);
    }
    RenderParams params = makeRenderParams(candidate, *volume_);
    scene_ = std::move(candidate);
    scene_json_ = std::move(candidate_json);
    resolved_tf_ = std::move(resolved);
    table_ = std::move(table);
    if (tf_changed && warnings != tf_warnings_) printWarnings(warnings);
    tf_warnings_ = std::move(warnings);
    params_ = params;
    ++revision_;
    return true;
  } catch (const std::exception& e) {
    error = e.what();
    return false;
  }
}

namespace {
std::filesystem::path recentFile() {
  std::filesystem::path dir;
  if (const char* xdg = std::getenv("XDG_CONFIG_HOME"); xdg && *xdg)
    dir = xdg;
  else if (const char* home = std::getenv("HOME"); home && *home)
    dir = std::filesystem::path(home) / ".config";
  else
    return {};
  return dir / "voxray" / "recent.txt";
}
constexpr std::size_t kMaxRecent = 10;
}  // namespace

void RecentFiles::load() {
  std::filesystem::path file = recentFile();
  if (file.empty()) return;
  std::ifstream in(file);
  std::string line;
  while (std::getline(in, line) && items_.size() < kMaxRecent)
    if (!line.empty()) items_.push_back(line);
}

void RecentFiles::add(const std::filesystem::path& path, bool persist) {
  std::string p = std::filesystem::absolute(path).lexically_normal().string();
  items_.erase(std::remove(items_.begin(), items_.end(), p), items_.end());
  items_.insert(items_.begin(), p);
  if (items_.size() > kMaxRecent) items_.resize(kMaxRecent);
  if (!persist) return;
  // Best effort: a read-only home must not stop the viewer.
  std::filesystem::path file = recentFile();
  if (file.empty()) return;
  std::error_code ec;
  std::filesystem::create_directories(file.parent_path(), ec);
  std::ofstream out(file);
  for (const auto& item : items_) out << item << "\n";
}

}  // namespace voxray::viewer
