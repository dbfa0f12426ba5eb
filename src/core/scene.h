#pragma once
// The scene: one plain description that every front end reads and writes as JSON
// (DESIGN.md §4). Volume data, appearance and algorithm are kept apart.
//
// Keys a user did not give stay std::nullopt here; their defaults depend on the
// volume (camera fit, data range) and are resolved by makeRenderParams.
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <glm/glm.hpp>
#include <nlohmann/json_fwd.hpp>

#include "core/raw_layout.h"

namespace voxray {

enum class Projection { perspective, orthographic };
enum class RenderMode { composite, accumulate, mip, minip, average, isosurface };
enum class Interpolation { linear, nearest };
enum class TfType { points, lut, bands, preset, file };
enum class ClipSpace { texture, world };

const char* renderModeName(RenderMode mode);

struct VolumeDesc {
  std::filesystem::path path;  // resolved against the scene file's folder
  std::optional<RawLayout> raw;
  std::string series;  // DICOM SeriesInstanceUID to open; empty: the largest series
};

struct CameraDesc {
  Projection projection = Projection::perspective;
  std::optional<glm::dvec3> position, target, up;
  double fov_deg = 30.0;
  std::optional<double> ortho_height;
};

struct ImageDesc {
  int width = 512;
  int height = 512;
  glm::dvec4 background{0.0, 0.0, 0.0, 1.0};
};

struct RenderDesc {
  RenderMode mode = RenderMode::composite;
  double step = 0.5;  // in units of the smallest voxel spacing
  bool jitter = true;
  double early_exit = 0.99;
  Interpolation interpolation = Interpolation::linear;
  std::optional<double> iso_value;
  int frames = 1;
};

struct Band {
  std::vector<double> thresholds;
  std::vector<glm::dvec4> colors;  // thresholds.size() + 1 colours, RGBA
};

struct TransferFunctionDesc {
  TfType type = TfType::points;
  std::vector<glm::dvec4> color_points;    // (value, r, g, b); empty: grey ramp over range
  std::vector<glm::dvec2> opacity_points;  // (value, alpha); empty: linear ramp over range
  std::optional<double> unit_distance;
  std::filesystem::path lut;               // PNG, resolved against the scene file's folder
  std::vector<glm::dvec4> lut_pixels;      // first row of `lut`, filled in by io
  std::optional<glm::dvec2> range;
  Band bands;
  std::string preset;
  std::filesystem::path file;              // tf.type 'file': a TF in another program's format
  std::string name;                        // which TF of `file`, when it holds several
  // Window/level in data units (both or neither): the TF is stretched onto
  // [level - window/2, level + window/2] (docs/RENDERING.md).
  std::optional<double> window, level;
};

struct ShadingDesc {
  bool enabled = false;
  double ambient = 0.2, diffuse = 0.8, specular = 0.0, shininess = 32.0;
  double gradient_h = 1.0;
  std::optional<double> threshold;
};

struct LightDesc {
  bool headlight = true;
  std::optional<glm::dvec3> position;
  glm::dvec3 color{1.0};
  double intensity = 1.0;
};

struct ClipDesc {
  std::vector<glm::dvec4> planes;
  ClipSpace space = ClipSpace::texture;
};

struct Scene {
  VolumeDesc volume;
  CameraDesc camera;
  ImageDesc image;
  RenderDesc render;
  TransferFunctionDesc tf;
  ShadingDesc shading;
  LightDesc light;
  ClipDesc clip;
};

// Most clip planes a scene may hold (the GL parameter block has room for this many).
inline constexpr int kMaxClipPlanes = 64;

// Parses a scene object. Every key is checked: an unknown key, a value of the wrong
// type or out of range throws Error naming `origin` (the file) and the dotted key.
// Relative paths are resolved against `base_dir`.
Scene sceneFromJson(const nlohmann::json& json, const std::string& origin,
                    const std::filesystem::path& base_dir);

// Writes every key (including defaults) so that sceneFromJson(sceneToJson(s)) == s.
// Paths are written relative to `base_dir` when they lie under it.
nlohmann::json sceneToJson(const Scene& scene, const std::filesystem::path& base_dir);

// Applies one `--set KEY=VALUE` to a scene object: VALUE is parsed as JSON, or taken
// as a bare string when it is not valid JSON. Objects along the dotted key are created.
// Whether the key exists is checked later, by sceneFromJson.
void applySetting(nlohmann::json& json, const std::string& assignment);

// Sets `value` at a dotted key ("render.mode"), creating the objects along it; what
// applySetting does once it has parsed VALUE. Errors start with `context`.
void setDottedKey(nlohmann::json& json, const std::string& key, nlohmann::json value, const std::string& context);

}  // namespace voxray
