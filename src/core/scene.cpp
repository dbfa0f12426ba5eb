#include "core/scene.h"

#include <cmath>
#include <set>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/json_text.h"

namespace voxray {

using nlohmann::json;

namespace {

template <typename Enum>
struct EnumName {
  Enum value;
  const char* name;
};

constexpr EnumName<Projection> kProjections[] = {{Projection::perspective, "perspective"},
                                                 {Projection::orthographic, "orthographic"}};
constexpr EnumName<RenderMode> kModes[] = {{RenderMode::composite, "composite"},   {RenderMode::accumulate, "accumulate"},
                                           {RenderMode::mip, "mip"},               {RenderMode::minip, "minip"},
                                           {RenderMode::average, "average"},       {RenderMode::isosurface, "isosurface"}};
constexpr EnumName<Interpolation> kInterpolations[] = {{Interpolation::linear, "linear"},
                                                       {Interpolation::nearest, "nearest"}};
constexpr EnumName<TfType> kTfTypes[] = {
    {TfType::points, "points"}, {TfType::lut, "lut"},   {TfType::bands, "bands"},
    {TfType::preset, "preset"}, {TfType::file, "file"}};
constexpr EnumName<ClipSpace> kClipSpaces[] = {{ClipSpace::texture, "texture"}, {ClipSpace::world, "world"}};

template <typename Enum, std::size_t N>
const char* enumToName(const EnumName<Enum> (&table)[N], Enum value) {
  for (const auto& e : table)
    if (e.value == value) return e.name;
  return "?";
}

// Reads one JSON object of the scene with typed getters and remembers which keys
// were read, so that a misspelled key is reported instead of silently ignored
// (the habit of pbrt's ParameterDictionary::ReportUnused).
class ObjectReader {
 public:
  ObjectReader(const json& object, std::string prefix, const std::string& origin)
      : object_(object), prefix_(std::move(prefix)), origin_(origin) {
    if (!object_.is_object()) fail(prefix_.empty() ? "the scene" : prefix_, "must be a JSON object");
  }

  bool has(const std::string& key) {
    used_.insert(key);
    return object_.contains(key) && !object_.at(key).is_null();
  }

  [[noreturn]] void fail(const std::string& key, const std::string& what) const {
    throw fileError(origin_, "scene key '" + key + "' " + what);
  }
  std::string keyName(const std::string& key) const { return prefix_.empty() ? key : prefix_ + "." + key; }
  const json& raw(const std::string& key) {
    used_.insert(key);
    return object_.at(key);
  }

  double number(const std::string& key, double fallback) {
    if (!has(key)) return fallback;
    return toNumber(object_.at(key), keyName(key));
  }
  std::optional<double> optionalNumber(const std::string& key) {
    if (!has(key)) return std::nullopt;
    return toNumber(object_.at(key), keyName(key));
  }
  int integer(const std::string& key, int fallback, int lo, int hi) {
    if (!has(key)) return fallback;
    double v = toNumber(object_.at(key), keyName(key));
    if (v != std::floor(v) || v < lo || v > hi)
      fail(keyName(key), "must be a whole number from " + std::to_string(lo) + " to " + std::to_string(hi));
    return int(v);
  }
  bool boolean(const std::string& key, bool fallback) {
    if (!has(key)) return fallback;
    const json& v = object_.at(key);
    if (!v.is_boolean()) fail(keyName(key), "must be true or false, got " + jsonText(v));
    return v.get<bool>();
  }
  std::string string(const std::string& key, const std::string& fallback) {
    if (!has(key)) return fallback;
    const json& v = object_.at(key);
    if (!v.is_string()) fail(keyName(key), "must be a string, got " + jsonText(v));
    return v.get<std::string>();
  }
  template <typename Enum, std::size_t N>
  Enum choice(const std::string& key, Enum fallback, const EnumName<Enum> (&table)[N]) {
    if (!has(key)) return fallback;
    std::string s = string(key, "");
    std::string names;
    for (const auto& e : table) {
      if (s == e.name) return e.value;
      names += names.empty() ? e.name : std::string(", ") + e.name;
    }
    fail(keyName(key), "is '" + s + "'; expected one of: " + names);
  }
  template <int N>
  glm::vec<N, double> vector(const json& v, const std::string& key) const {
    if (!v.is_array() || v.size() != N) fail(key, "must be an array of " + std::to_string(N) + " numbers, got " + jsonText(v));
    glm::vec<N, double> out;
    for (int i = 0; i < N; ++i) out[i] = toNumber(v[i], key);
    return out;
  }
  template <int N>
  std::optional<glm::vec<N, double>> optionalVector(const std::string& key) {
    if (!has(key)) return std::nullopt;
    return vector<N>(object_.at(key), keyName(key));
  }
  template <int N>
  std::vector<glm::vec<N, double>> vectorList(const std::string& key) {
    std::vector<glm::vec<N, double>> out;
    if (!has(key)) return out;
    const json& v = object_.at(key);
    if (!v.is_array()) fail(keyName(key), "must be an array of [" + std::to_string(N) + " numbers] entries");
    for (const json& e : v) out.push_back(vector<N>(e, keyName(key)));
    return out;
  }
  // Reports the first key that no getter asked for.
  void rejectUnknownKeys() const {
    for (auto it = object_.begin(); it != object_.end(); ++it)
      if (!used_.count(it.key()))
        throw fileError(origin_, "unknown scene key '" + keyName(it.key()) +
                                     "' (see DESIGN.md §4 or docs/SCENE.md for the keys)");
  }
  ObjectReader child(const std::string& key) {
    static const json kEmpty = json::object();
    if (!has(key)) return ObjectReader(kEmpty, keyName(key), origin_);
    return ObjectReader(object_.at(key), keyName(key), origin_);
  }

 private:
  double toNumber(const json& v, const std::string& key) const {
    if (!v.is_number()) fail(key, "must be a number, got " + jsonText(v));
    double d = v.get<double>();
    if (!std::isfinite(d)) fail(key, "must be finite");
    return d;
  }

  const json& object_;
  std::string prefix_;
  const std::string& origin_;
  std::set<std::string> used_;
};

std::filesystem::path resolvePath(const std::string& p, const std::filesystem::path& base_dir) {
  std::filesystem::path path(p);
  if (path.is_relative() && !base_dir.empty()) path = base_dir / path;
  return path.lexically_normal();
}

void requireRange(ObjectReader& r, const std::string& key, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi))
    r.fail(r.keyName(key), "is " + std::to_string(value) + "; it must lie in [" + std::to_string(lo) + ", " +
                               std::to_string(hi) + "]");
}

RawLayout readRawLayout(ObjectReader r) {
  RawLayout raw;
  if (!r.has("dims")) r.fail(r.keyName("dims"), "is required for a raw volume");
  glm::dvec3 dims = *r.optionalVector<3>("dims");
  for (int a = 0; a < 3; ++a) {
    if (dims[a] < 1 || dims[a] != std::floor(dims[a]) || dims[a] > 1e6)
      r.fail(r.keyName("dims"), "must hold three whole numbers from 1 to 1000000");
    raw.dims[a] = std::int64_t(dims[a]);
  }
  std::string type = r.string("type", "uint8");
  auto parsed = parseScalarType(type);
  if (!parsed) r.fail(r.keyName("type"), "is '" + type + "'; expected uint8, int8, uint16, int16, uint32, int32, float32 or float64");
  raw.type = *parsed;
  std::string endian = r.string("endian", "little");
  if (endian != "little" && endian != "big") r.fail(r.keyName("endian"), "must be 'little' or 'big'");
  raw.big_endian = endian == "big";
  raw.spacing = r.optionalVector<3>("spacing").value_or(glm::dvec3(1.0));
  for (int a = 0; a < 3; ++a)
    if (!(raw.spacing[a] > 0)) r.fail(r.keyName("spacing"), "must be positive");
  double offset = r.number("offset", 0.0);
  if (offset < 0 || offset != std::floor(offset)) r.fail(r.keyName("offset"), "must be a whole number of bytes >= 0");
  raw.offset = std::uint64_t(offset);
  r.rejectUnknownKeys();
  return raw;
}

}  // namespace

const char* renderModeName(RenderMode mode) { return enumToName(kModes, mode); }

Scene sceneFromJson(const json& root, const std::string& origin, const std::filesystem::path& base_dir) {
  Scene s;
  ObjectReader top(root, "", origin);

  {
    ObjectReader r = top.child("volume");
    std::string path = r.string("path", "");
    if (!path.empty()) s.volume.path = resolvePath(path, base_dir);
    if (r.has("raw")) s.volume.raw = readRawLayout(r.child("raw"));
    s.volume.series = r.string("series", "");
    if (r.has("series") && s.volume.series.empty()) r.fail(r.keyName("series"), "must be a SeriesInstanceUID, not empty");
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("camera");
    s.camera.projection = r.choice("projection", s.camera.projection, kProjections);
    s.camera.position = r.optionalVector<3>("position");
    s.camera.target = r.optionalVector<3>("target");
    s.camera.up = r.optionalVector<3>("up");
    s.camera.fov_deg = r.number("fov_deg", s.camera.fov_deg);
    requireRange(r, "fov_deg", s.camera.fov_deg, 0.1, 179.0);
    s.camera.ortho_height = r.optionalNumber("ortho_height");
    if (s.camera.ortho_height && !(*s.camera.ortho_height > 0)) r.fail(r.keyName("ortho_height"), "must be positive");
    if (s.camera.up && glm::length(*s.camera.up) == 0) r.fail(r.keyName("up"), "must not be the zero vector");
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("image");
    s.image.width = r.integer("width", s.image.width, 1, 16384);
    s.image.height = r.integer("height", s.image.height, 1, 16384);
    s.image.background = r.optionalVector<4>("background").value_or(s.image.background);
    for (int c = 0; c < 4; ++c) requireRange(r, "background", s.image.background[c], 0.0, 1.0);
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("render");
    s.render.mode = r.choice("mode", s.render.mode, kModes);
    s.render.step = r.number("step", s.render.step);
    requireRange(r, "step", s.render.step, 1e-3, 100.0);
    s.render.jitter = r.boolean("jitter", s.render.jitter);
    s.render.early_exit = r.number("early_exit", s.render.early_exit);
    requireRange(r, "early_exit", s.render.early_exit, 0.0, 1.0);
    s.render.interpolation = r.choice("interpolation", s.render.interpolation, kInterpolations);
    s.render.iso_value = r.optionalNumber("iso_value");
    s.render.frames = r.integer("frames", s.render.frames, 1, 4096);
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("tf");
    s.tf.type = r.choice("type", s.tf.type, kTfTypes);
    s.tf.color_points = r.vectorList<4>("color_points");
    s.tf.opacity_points = r.vectorList<2>("opacity_points");
    for (const auto& p : s.tf.color_points)
      for (int c = 1; c < 4; ++c) requireRange(r, "color_points", p[c], 0.0, 1.0);
    for (const auto& p : s.tf.opacity_points) requireRange(r, "opacity_points", p[1], 0.0, 1.0);
    s.tf.unit_distance = r.optionalNumber("unit_distance");
    if (s.tf.unit_distance && !(*s.tf.unit_distance > 0)) r.fail(r.keyName("unit_distance"), "must be positive");
    std::string lut = r.string("lut", "");
    if (!lut.empty()) s.tf.lut = resolvePath(lut, base_dir);
    s.tf.range = r.optionalVector<2>("range");
    if (s.tf.range && !((*s.tf.range)[1] > (*s.tf.range)[0])) r.fail(r.keyName("range"), "must be [lo, hi] with lo < hi");
    if (r.has("bands")) {
      ObjectReader b = r.child("bands");
      if (b.has("thresholds")) {
        const json& t = b.raw("thresholds");
        if (!t.is_array()) b.fail(b.keyName("thresholds"), "must be an array of numbers");
        for (const json& v : t) {
          if (!v.is_number() || !std::isfinite(v.get<double>()))
            b.fail(b.keyName("thresholds"), "must be an array of finite numbers");
          s.tf.bands.thresholds.push_back(v.get<double>());
        }
      }
      s.tf.bands.colors = b.vectorList<4>("colors");
      b.rejectUnknownKeys();  // a misspelled key first: it explains a missing list
      for (std::size_t i = 1; i < s.tf.bands.thresholds.size(); ++i)
        if (!(s.tf.bands.thresholds[i] > s.tf.bands.thresholds[i - 1]))
          b.fail(b.keyName("thresholds"), "must increase strictly");
      if (s.tf.bands.colors.size() != s.tf.bands.thresholds.size() + 1)
        b.fail(b.keyName("colors"), "must hold one colour more than there are thresholds (" +
                                        std::to_string(s.tf.bands.thresholds.size() + 1) + ")");
      for (const auto& c : s.tf.bands.colors)
        for (int k = 0; k < 4; ++k) requireRange(b, "colors", c[k], 0.0, 1.0);
    }
    s.tf.preset = r.string("preset", "");
    std::string file = r.string("file", "");
    if (!file.empty()) s.tf.file = resolvePath(file, base_dir);
    s.tf.name = r.string("name", "");
    s.tf.window = r.optionalNumber("window");
    s.tf.level = r.optionalNumber("level");
    if (s.tf.window.has_value() != s.tf.level.has_value())
      r.fail(r.keyName(s.tf.window ? "level" : "window"), "is required with tf." + std::string(s.tf.window ? "window" : "level"));
    if (s.tf.window && !(*s.tf.window > 0)) r.fail(r.keyName("window"), "must be positive");
    if (s.tf.type == TfType::file && s.tf.file.empty()) r.fail(r.keyName("file"), "is required when tf.type is 'file'");
    if (s.tf.type == TfType::lut && s.tf.lut.empty()) r.fail(r.keyName("lut"), "is required when tf.type is 'lut'");
    if (s.tf.type == TfType::bands && s.tf.bands.colors.empty())
      r.fail(r.keyName("bands"), "is required when tf.type is 'bands'");
    if (s.tf.type == TfType::preset && s.tf.preset.empty())
      r.fail(r.keyName("preset"), "is required when tf.type is 'preset' (see presets/)");
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("shading");
    s.shading.enabled = r.boolean("enabled", s.shading.enabled);
    s.shading.ambient = r.number("ambient", s.shading.ambient);
    s.shading.diffuse = r.number("diffuse", s.shading.diffuse);
    s.shading.specular = r.number("specular", s.shading.specular);
    s.shading.shininess = r.number("shininess", s.shading.shininess);
    requireRange(r, "ambient", s.shading.ambient, 0.0, 10.0);
    requireRange(r, "diffuse", s.shading.diffuse, 0.0, 10.0);
    requireRange(r, "specular", s.shading.specular, 0.0, 10.0);
    requireRange(r, "shininess", s.shading.shininess, 0.0, 10000.0);
    s.shading.gradient_h = r.number("gradient_h", s.shading.gradient_h);
    requireRange(r, "gradient_h", s.shading.gradient_h, 0.01, 16.0);
    s.shading.threshold = r.optionalNumber("threshold");
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("light");
    s.light.headlight = r.boolean("headlight", s.light.headlight);
    s.light.position = r.optionalVector<3>("position");
    s.light.color = r.optionalVector<3>("color").value_or(s.light.color);
    s.light.intensity = r.number("intensity", s.light.intensity);
    requireRange(r, "intensity", s.light.intensity, 0.0, 1000.0);
    if (!s.light.headlight && !s.light.position)
      r.fail(r.keyName("position"), "is required when light.headlight is false");
    r.rejectUnknownKeys();
  }
  {
    ObjectReader r = top.child("clip");
    s.clip.planes = r.vectorList<4>("planes");
    if (s.clip.planes.size() > std::size_t(kMaxClipPlanes))
      r.fail(r.keyName("planes"), "holds " + std::to_string(s.clip.planes.size()) + " planes; at most " +
                                      std::to_string(kMaxClipPlanes) + " are supported");
    for (const auto& p : s.clip.planes)
      if (glm::length(glm::dvec3(p)) == 0) r.fail(r.keyName("planes"), "holds a plane whose normal (a, b, c) is zero");
    s.clip.space = r.choice("space", s.clip.space, kClipSpaces);
    r.rejectUnknownKeys();
  }
  top.rejectUnknownKeys();
  return s;
}

namespace {
template <int N>
json toJson(const glm::vec<N, double>& v) {
  json a = json::array();
  for (int i = 0; i < N; ++i) a.push_back(v[i]);
  return a;
}
template <int N>
json toJson(const std::vector<glm::vec<N, double>>& list) {
  json a = json::array();
  for (const auto& v : list) a.push_back(toJson(v));
  return a;
}
std::string relativePath(const std::filesystem::path& p, const std::filesystem::path& base_dir) {
  if (base_dir.empty() || p.empty()) return p.string();
  std::filesystem::path absolute = std::filesystem::absolute(p).lexically_normal();
  std::filesystem::path rel = absolute.lexically_relative(std::filesystem::absolute(base_dir).lexically_normal());
  return rel.empty() ? absolute.string() : rel.string();
}
}  // namespace

json sceneToJson(const Scene& s, const std::filesystem::path& base_dir) {
  json j;
  j["volume"]["path"] = relativePath(s.volume.path, base_dir);
  if (s.volume.raw) {
    const RawLayout& r = *s.volume.raw;
    j["volume"]["raw"] = {{"dims", {r.dims[0], r.dims[1], r.dims[2]}},
                          {"type", scalarTypeName(r.type)},
                          {"endian", r.big_endian ? "big" : "little"},
                          {"spacing", toJson(r.spacing)},
                          {"offset", r.offset}};
  }
  if (!s.volume.series.empty()) j["volume"]["series"] = s.volume.series;
  json& cam = j["camera"];
  cam["projection"] = enumToName(kProjections, s.camera.projection);
  if (s.camera.position) cam["position"] = toJson(*s.camera.position);
  if (s.camera.target) cam["target"] = toJson(*s.camera.target);
  if (s.camera.up) cam["up"] = toJson(*s.camera.up);
  cam["fov_deg"] = s.camera.fov_deg;
  if (s.camera.ortho_height) cam["ortho_height"] = *s.camera.ortho_height;
  j["image"] = {{"width", s.image.width}, {"height", s.image.height}, {"background", toJson(s.image.background)}};
  json& r = j["render"];
  r["mode"] = renderModeName(s.render.mode);
  r["step"] = s.render.step;
  r["jitter"] = s.render.jitter;
  r["early_exit"] = s.render.early_exit;
  r["interpolation"] = enumToName(kInterpolations, s.render.interpolation);
  if (s.render.iso_value) r["iso_value"] = *s.render.iso_value;
  r["frames"] = s.render.frames;
  json& tf = j["tf"];
  tf["type"] = enumToName(kTfTypes, s.tf.type);
  if (!s.tf.color_points.empty()) tf["color_points"] = toJson(s.tf.color_points);
  if (!s.tf.opacity_points.empty()) tf["opacity_points"] = toJson(s.tf.opacity_points);
  if (s.tf.unit_distance) tf["unit_distance"] = *s.tf.unit_distance;
  if (!s.tf.lut.empty()) tf["lut"] = relativePath(s.tf.lut, base_dir);
  if (s.tf.range) tf["range"] = toJson(*s.tf.range);
  if (!s.tf.bands.colors.empty())
    tf["bands"] = {{"thresholds", s.tf.bands.thresholds}, {"colors", toJson(s.tf.bands.colors)}};
  if (!s.tf.preset.empty()) tf["preset"] = s.tf.preset;
  if (!s.tf.file.empty()) tf["file"] = relativePath(s.tf.file, base_dir);
  if (!s.tf.name.empty()) tf["name"] = s.tf.name;
  if (s.tf.window) tf["window"] = *s.tf.window;
  if (s.tf.level) tf["level"] = *s.tf.level;
  json& sh = j["shading"];
  sh = {{"enabled", s.shading.enabled},   {"ambient", s.shading.ambient},     {"diffuse", s.shading.diffuse},
        {"specular", s.shading.specular}, {"shininess", s.shading.shininess}, {"gradient_h", s.shading.gradient_h}};
  if (s.shading.threshold) sh["threshold"] = *s.shading.threshold;
  json& l = j["light"];
  l = {{"headlight", s.light.headlight}, {"color", toJson(s.light.color)}, {"intensity", s.light.intensity}};
  if (s.light.position) l["position"] = toJson(*s.light.position);
  j["clip"] = {{"planes", toJson(s.clip.planes)}, {"space", enumToName(kClipSpaces, s.clip.space)}};
  return j;
}

void setDottedKey(json& root, const std::string& key, json value, const std::string& context) {
  json* node = &root;
  std::size_t start = 0;
  while (true) {
    std::size_t dot = key.find('.', start);
    std::string part = key.substr(start, dot == std::string::npos ? std::string::npos : dot - start);
    if (part.empty()) throw Error(context + ": the key '" + key + "' has an empty part");
    if (!node->is_object()) {
      if (!node->is_null()) throw Error(context + ": '" + key.substr(0, start - 1) + "' is not an object");
      *node = json::object();
    }
    node = &(*node)[part];
    if (dot == std::string::npos) break;
    start = dot + 1;
  }
  *node = std::move(value);
}

void applySetting(json& root, const std::string& assignment) {
  std::size_t eq = assignment.find('=');
  if (eq == std::string::npos || eq == 0)
    throw Error("--set '" + assignment + "': expected KEY=VALUE, e.g. --set render.mode=mip");
  std::string text = assignment.substr(eq + 1);
  json value = json::parse(text, nullptr, /*allow_exceptions=*/false);
  if (value.is_discarded()) value = text;  // not JSON: the bare string
  setDottedKey(root, assignment.substr(0, eq), std::move(value), "--set '" + assignment + "'");
}

}  // namespace voxray
