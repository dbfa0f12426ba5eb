#include "io/tf_formats.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>
#include <pugixml.hpp>

#include "core/error.h"
#include "core/json_text.h"
#include "core/transfer_function.h"
#include "io/scene_file.h"

namespace voxray {

using nlohmann::json;

namespace {

// Collects the points of one TF with the checks every format shares, and the warnings.
class TfBuilder {
 public:
  explicit TfBuilder(const std::filesystem::path& file) : file_(file.string()) {}

  [[noreturn]] void fail(const std::string& what) const { throw fileError(file_, what); }
  void warn(const std::string& what) { out_.warnings.push_back(file_ + ": " + what); }

  double finite(double v, const std::string& where) const {
    if (!std::isfinite(v)) fail(where + " holds a value that is not a finite number");
    return v;
  }
  void color(double x, glm::dvec3 c, const std::string& where) {
    for (int k = 0; k < 3; ++k)
      if (!(finite(c[k], where) >= 0.0 && c[k] <= 1.0))
        fail(where + ": colour component " + std::to_string(c[k]) + " lies outside [0, 1]");
    out_.tf.color_points.push_back({finite(x, where), c.r, c.g, c.b});
  }
  void opacity(double x, double a, const std::string& where) {
    if (!(finite(a, where) >= 0.0 && a <= 1.0)) fail(where + ": opacity " + std::to_string(a) + " lies outside [0, 1]");
    out_.tf.opacity_points.push_back({finite(x, where), a});
  }
  // VTK's per-segment midpoint/sharpness shape the curve between two points; voxray's
  // segments are straight, which is what (0.5, 0) means.
  void shape(double midpoint, double sharpness) {
    if (midpoint != 0.5 || sharpness != 0.0) ++shaped_;
  }
  void flushShapes(const std::string& what) {
    if (shaped_ > 0)
      warn(what + ": " + std::to_string(shaped_) +
           " point(s) have a midpoint other than 0.5 or a sharpness other than 0; voxray joins points by straight lines");
    shaped_ = 0;
  }
  void gradientOpacity(const std::vector<double>& alphas, const std::string& what) {
    if (std::any_of(alphas.begin(), alphas.end(), [](double a) { return a != 1.0; }))
      warn(what + " is not the constant 1; voxray has no gradient opacity and ignores it");
  }
  void shading(bool shade, double ambient, double diffuse, double specular, double power) {
    if (!shade) return;
    // The TF file carries no scene: voxray's shading keys stay the scene's own.
    char line[512];
    std::snprintf(line, sizeof line,
                  "the file asks for shading (ambient %g, diffuse %g, specular %g, specular power %g), which is not "
                  "part of a voxray TF; to use it set shading.enabled=true shading.ambient=%g shading.diffuse=%g "
                  "shading.specular=%g shading.shininess=%g",
                  ambient, diffuse, specular, power, ambient, diffuse, specular, power);
    warn(line);
  }
  TfFileContents finish() {
    if (out_.tf.color_points.empty()) fail("the transfer function has no colour points");
    auto byValue = [](const auto& a, const auto& b) { return a[0] < b[0]; };
    std::stable_sort(out_.tf.color_points.begin(), out_.tf.color_points.end(), byValue);
    std::stable_sort(out_.tf.opacity_points.begin(), out_.tf.opacity_points.end(), byValue);
    // No opacity: a ramp over the colour points' span (what ParaView pairs with a colour map).
    if (out_.tf.opacity_points.empty())
      out_.tf.opacity_points = {{out_.tf.color_points.front()[0], 0.0}, {out_.tf.color_points.back()[0], 1.0}};
    return std::move(out_);
  }
  TfFileContents& contents() { return out_; }

  // Inserts `per_segment - 1` colour points into each segment, blended by `blend`, so that
  // voxray's RGB segments follow another colour space's path.
  template <typename Blend>
  void resampleColors(int per_segment, Blend blend) {
    auto& c = out_.tf.color_points;
    std::stable_sort(c.begin(), c.end(), [](const auto& a, const auto& b) { return a[0] < b[0]; });
    std::vector<glm::dvec4> out;
    for (std::size_t i = 0; i < c.size(); ++i) {
      out.push_back(c[i]);
      if (i + 1 == c.size() || !(c[i + 1][0] > c[i][0])) continue;
      for (int k = 1; k < per_segment; ++k) {
        double t = double(k) / per_segment;
        glm::dvec3 rgb = blend(glm::dvec3(c[i][1], c[i][2], c[i][3]), glm::dvec3(c[i + 1][1], c[i + 1][2], c[i + 1][3]), t);
        out.push_back({c[i][0] + (c[i + 1][0] - c[i][0]) * t, rgb.r, rgb.g, rgb.b});
      }
    }
    c = std::move(out);
  }

 private:
  std::string file_;
  TfFileContents out_;
  int shaped_ = 0;
};

std::string joinNames(const std::vector<std::string>& names) {
  std::string s;
  for (const auto& n : names) s += (s.empty() ? "'" : ", '") + n + "'";
  return s.empty() ? "none" : s;
}

// Picks the entry called `name` (or the only one) from `names`; the error lists them.
std::size_t pickByName(const TfBuilder& b, const std::vector<std::string>& names, const std::string& name) {
  if (names.empty()) b.fail("holds no transfer function");
  for (std::size_t i = 0; i < names.size(); ++i) {
    if (names.size() > 1 && names[i].empty())
      b.fail("transfer function " + std::to_string(i + 1) + " of " + std::to_string(names.size()) +
             " has no name, so tf.name cannot pick it");
    for (std::size_t j = 0; j < i; ++j)
      if (names[j] == names[i]) b.fail("holds two transfer functions named '" + names[i] + "'");
  }
  if (name.empty()) {
    if (names.size() == 1) return 0;
    b.fail("holds " + std::to_string(names.size()) + " transfer functions; choose one with tf.name: " + joinNames(names));
  }
  for (std::size_t i = 0; i < names.size(); ++i)
    if (names[i] == name) return i;
  b.fail("no transfer function named '" + name + "' (the file holds " + joinNames(names) + ")");
}

double jsonNumber(const TfBuilder& b, const json& v, const std::string& where) {
  if (!v.is_number()) b.fail(where + " must hold numbers, got " + jsonText(v));
  return b.finite(v.get<double>(), where);
}

// A flat array of numbers in groups of `group`.
std::vector<double> jsonGroups(const TfBuilder& b, const json& v, std::size_t group, const std::string& where) {
  if (!v.is_array() || v.size() % group != 0 || v.empty())
    b.fail(where + " must be a non-empty array of numbers in groups of " + std::to_string(group));
  std::vector<double> out;
  for (const json& e : v) out.push_back(jsonNumber(b, e, where));
  return out;
}

// --- voxray presets: {"description": ..., "tf": {...}} ---------------------------------

TfFileContents readVoxray(const std::filesystem::path& file, const json& root) {
  json wrapper = {{"volume", {{"path", "unused"}}}, {"tf", root.at("tf")}};
  TfFileContents c;
  c.tf = sceneFromJson(wrapper, file.string(), file.parent_path()).tf;
  if (c.tf.type == TfType::preset || c.tf.type == TfType::file)
    throw fileError(file.string(), "a preset may not name another preset or TF file");
  if (root.contains("description") && root.at("description").is_string()) c.description = root.at("description");
  return c;
}

// --- Colour spaces: ParaView's Lab and Diverging blends ----------------------------------
// sRGB (IEC 61966-2-1) with the D65 white point, CIE L*a*b*, and Moreland's Msh ("Diverging
// Color Maps for Scientific Visualization", 2009), written from the published definitions.

constexpr double kPi = 3.14159265358979323846;
constexpr glm::dvec3 kD65(0.95047, 1.0, 1.08883);
constexpr double kLabEpsilon = 216.0 / 24389.0, kLabKappa = 24389.0 / 27.0;

double srgbToLinear(double c) { return c <= 0.04045 ? c / 12.92 : std::pow((c + 0.055) / 1.055, 2.4); }
double linearToSrgb(double c) {
  c = std::clamp(c, 0.0, 1.0);
  return c <= 0.0031308 ? 12.92 * c : 1.055 * std::pow(c, 1.0 / 2.4) - 0.055;
}
double labF(double t) { return t > kLabEpsilon ? std::cbrt(t) : (kLabKappa * t + 16.0) / 116.0; }
double labFInverse(double f) { return f * f * f > kLabEpsilon ? f * f * f : (116.0 * f - 16.0) / kLabKappa; }

glm::dvec3 rgbToLab(glm::dvec3 c) {
  glm::dvec3 l(srgbToLinear(c.r), srgbToLinear(c.g), srgbToLinear(c.b));
  glm::dvec3 xyz(0.4124564 * l.r + 0.3575761 * l.g + 0.1804375 * l.b, 0.2126729 * l.r + 0.7151522 * l.g + 0.0721750 * l.b,
                 0.0193339 * l.r + 0.1191920 * l.g + 0.9503041 * l.b);
  double fx = labF(xyz.x / kD65.x), fy = labF(xyz.y / kD65.y), fz = labF(xyz.z / kD65.z);
  return {116.0 * fy - 16.0, 500.0 * (fx - fy), 200.0 * (fy - fz)};
}

glm::dvec3 labToRgb(glm::dvec3 lab) {
  double fy = (lab.x + 16.0) / 116.0, fx = fy + lab.y / 500.0, fz = fy - lab.z / 200.0;
  glm::dvec3 xyz(kD65.x * labFInverse(fx), kD65.y * labFInverse(fy), kD65.z * labFInverse(fz));
  return {linearToSrgb(3.2404542 * xyz.x - 1.5371385 * xyz.y - 0.4985314 * xyz.z),
          linearToSrgb(-0.9692660 * xyz.x + 1.8760108 * xyz.y + 0.0415560 * xyz.z),
          linearToSrgb(0.0556434 * xyz.x - 0.2040259 * xyz.y + 1.0572252 * xyz.z)};
}

glm::dvec3 labBlend(glm::dvec3 a, glm::dvec3 b, double t) { return labToRgb(glm::mix(rgbToLab(a), rgbToLab(b), t)); }

glm::dvec3 labToMsh(glm::dvec3 lab) {
  double m = glm::length(lab);
  return {m, m > 0 ? std::acos(std::clamp(lab.x / m, -1.0, 1.0)) : 0.0, std::atan2(lab.z, lab.y)};
}
glm::dvec3 mshToLab(glm::dvec3 msh) {
  return {msh.x * std::cos(msh.y), msh.x * std::sin(msh.y) * std::cos(msh.z), msh.x * std::sin(msh.y) * std::sin(msh.z)};
}
// The hue an unsaturated end takes toward a saturated one, so that the blend does not
// swing through unrelated hues.
double adjustHue(glm::dvec3 saturated, double m_unsaturated) {
  if (saturated.x >= m_unsaturated) return saturated.z;
  double spin = saturated.y * std::sqrt(m_unsaturated * m_unsaturated - saturated.x * saturated.x) /
                (saturated.x * std::sin(saturated.y));
  return saturated.z > -kPi / 3.0 ? saturated.z + spin : saturated.z - spin;
}

glm::dvec3 divergingBlend(glm::dvec3 a, glm::dvec3 b, double t) {
  glm::dvec3 m1 = labToMsh(rgbToLab(a)), m2 = labToMsh(rgbToLab(b));
  double hue_gap = std::abs(std::remainder(m1.z - m2.z, 2.0 * kPi));
  // Two saturated, distinct hues meet in an unsaturated white in the middle.
  if (m1.y > 0.05 && m2.y > 0.05 && hue_gap > kPi / 3.0) {
    double white = std::max({m1.x, m2.x, 88.0});
    if (t < 0.5) {
      m2 = {white, 0.0, 0.0};
      t *= 2.0;
    } else {
      m1 = {white, 0.0, 0.0};
      t = 2.0 * t - 1.0;
    }
  }
  if (m1.y < 0.05 && m2.y > 0.05)
    m1.z = adjustHue(m2, m1.x);
  else if (m2.y < 0.05 && m1.y > 0.05)
    m2.z = adjustHue(m1, m2.x);
  return labToRgb(mshToLab(glm::mix(m1, m2, t)));
}

// Colour points inserted per segment when a map blends in Lab or Msh.
constexpr int kColorSpaceSamples = 32;

// --- ParaView colour maps: [{"Name", "RGBPoints", "Points", "ColorSpace", ...}, ...] ----

std::vector<json> paraViewMaps(const json& root) {
  if (root.is_array()) return std::vector<json>(root.begin(), root.end());
  return {root};
}

std::string paraViewName(const json& map) {
  return map.is_object() && map.contains("Name") && map.at("Name").is_string() ? map.at("Name").get<std::string>() : "";
}

TfFileContents readParaView(const std::filesystem::path& file, const json& root, const std::string& name) {
  TfBuilder b(file);
  std::vector<json> maps = paraViewMaps(root);
  std::vector<std::string> names;
  for (const json& m : maps) names.push_back(paraViewName(m));
  const json& map = maps[pickByName(b, names, name)];
  if (!map.is_object()) b.fail("a ParaView colour map must be a JSON object");
  if (!map.contains("RGBPoints")) {
    if (map.contains("IndexedColors")) b.fail("holds only IndexedColors (a categorical map); voxray needs RGBPoints");
    b.fail("a ParaView colour map needs RGBPoints");
  }
  std::vector<double> rgb = jsonGroups(b, map.at("RGBPoints"), 4, "RGBPoints");
  for (std::size_t i = 0; i < rgb.size(); i += 4) b.color(rgb[i], {rgb[i + 1], rgb[i + 2], rgb[i + 3]}, "RGBPoints");
  if (map.contains("Points")) {
    std::vector<double> p = jsonGroups(b, map.at("Points"), 4, "Points");
    for (std::size_t i = 0; i < p.size(); i += 4) {
      b.opacity(p[i], p[i + 1], "Points");
      b.shape(p[i + 2], p[i + 3]);
    }
    b.flushShapes("Points");
  }
  if (map.contains("ColorSpace")) {
    const json& cs = map.at("ColorSpace");
    std::string space = cs.is_string() ? cs.get<std::string>() : jsonText(cs);
    const std::string resampled = " is resampled, " + std::to_string(kColorSpaceSamples) +
                                  " RGB points per segment, since voxray blends colour points in RGB";
    if (space == "Lab" || space == "CIELAB") {
      b.resampleColors(kColorSpaceSamples, labBlend);
      b.warn("ColorSpace '" + space + "'" + resampled);
    } else if (space == "Lab/CIEDE2000") {
      b.resampleColors(kColorSpaceSamples, labBlend);
      b.warn("ColorSpace 'Lab/CIEDE2000'" + resampled + ", following the straight Lab path (ParaView spaces its "
             "steps by CIEDE2000 distance)");
    } else if (space == "Diverging") {
      b.resampleColors(kColorSpaceSamples, divergingBlend);
      b.warn("ColorSpace 'Diverging' (Moreland's Msh blend)" + resampled);
    } else if (space != "RGB") {
      b.warn("ColorSpace '" + space + "' is interpolated in RGB here (voxray blends colour points in RGB); "
             "colours between the points differ");
    }
  }
  if (map.contains("NanColor")) b.warn("NanColor is not used (voxray has no colour for NaN values)");
  for (const char* key : {"AnnotatedValues", "Annotations", "IndexedColors"})
    if (map.contains(key)) b.warn(std::string(key) + " is not used (voxray has no categorical colours)");
  return b.finish();
}

// --- 3D Slicer presets.xml: <VolumeProperty name=... colorTransfer="N x r g b ..."/> -----

// "N v1 ... vN": the count first, then the values, a multiple of `group`.
std::vector<double> slicerList(const TfBuilder& b, const pugi::xml_node& node, const char* attr, std::size_t group,
                               const std::string& who) {
  const std::string where = who + " " + attr;
  std::istringstream in(node.attribute(attr).as_string());
  std::vector<double> v;
  std::string token;
  while (in >> token) {
    char* end = nullptr;
    double d = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') b.fail(where + ": '" + token + "' is not a number");
    v.push_back(b.finite(d, where));
  }
  if (v.empty()) b.fail(where + " is missing or empty");
  double n = v.front();
  if (n != std::floor(n) || n < 0 || n != double(v.size() - 1)) {
    char count[32];
    std::snprintf(count, sizeof count, "%g", n);  // not cast: 1e30 has no integer type
    b.fail(where + " says " + count + " values but holds " + std::to_string(v.size() - 1));
  }
  if ((v.size() - 1) % group != 0 || v.size() == 1)
    b.fail(where + " must hold groups of " + std::to_string(group) + " values, got " + std::to_string(v.size() - 1));
  v.erase(v.begin());
  return v;
}

pugi::xml_document loadXml(const std::filesystem::path& file) {
  pugi::xml_document doc;
  pugi::xml_parse_result r = doc.load_file(file.c_str());
  if (!r) throw fileError(file.string(), std::string("invalid XML: ") + r.description() + " at byte " + std::to_string(r.offset));
  return doc;
}

std::vector<pugi::xml_node> slicerProperties(const pugi::xml_document& doc) {
  std::vector<pugi::xml_node> nodes;
  for (const pugi::xpath_node& n : doc.select_nodes("//VolumeProperty")) nodes.push_back(n.node());
  return nodes;
}

TfFileContents readSlicerXml(const std::filesystem::path& file, const std::string& name) {
  TfBuilder b(file);
  pugi::xml_document doc = loadXml(file);
  std::vector<pugi::xml_node> nodes = slicerProperties(doc);
  std::vector<std::string> names;
  for (const auto& n : nodes) names.push_back(n.attribute("name").as_string());
  const pugi::xml_node p = nodes[pickByName(b, names, name)];
  const std::string who = "VolumeProperty '" + std::string(p.attribute("name").as_string()) + "'";
  std::vector<double> c = slicerList(b, p, "colorTransfer", 4, who);
  for (std::size_t i = 0; i < c.size(); i += 4) b.color(c[i], {c[i + 1], c[i + 2], c[i + 3]}, who + " colorTransfer");
  std::vector<double> o = slicerList(b, p, "scalarOpacity", 2, who);
  for (std::size_t i = 0; i < o.size(); i += 2) b.opacity(o[i], o[i + 1], who + " scalarOpacity");
  if (p.attribute("gradientOpacity")) {
    std::vector<double> g = slicerList(b, p, "gradientOpacity", 2, who), alphas;
    for (std::size_t i = 1; i < g.size(); i += 2) alphas.push_back(g[i]);
    b.gradientOpacity(alphas, who + " gradientOpacity");
  }
  if (p.attribute("interpolation") && p.attribute("interpolation").as_int(1) != 1)
    b.warn(who + " asks for nearest interpolation, a render setting in voxray (render.interpolation=nearest)");
  b.shading(p.attribute("shade").as_int(0) != 0, p.attribute("ambient").as_double(0.1), p.attribute("diffuse").as_double(0.7),
            p.attribute("specular").as_double(0.2), p.attribute("specularPower").as_double(10.0));
  return b.finish();
}

// --- 3D Slicer .vp.json: volumeProperties[0].components[0] -------------------------------

const json& member(const TfBuilder& b, const json& object, const std::string& key, const std::string& where) {
  if (!object.is_object() || !object.contains(key)) b.fail(where + " needs '" + key + "'");
  return object.at(key);
}

const json& firstOf(TfBuilder& b, const json& object, const std::string& key, const std::string& where) {
  const json& list = member(b, object, key, where);
  if (!list.is_array() || list.empty()) b.fail(where + "." + key + " must be a non-empty array");
  if (list.size() > 1)
    b.warn(where + "." + key + " holds " + std::to_string(list.size()) + " entries; voxray uses the first");
  return list.front();
}

TfFileContents readSlicerJson(const std::filesystem::path& file, const json& root) {
  TfBuilder b(file);
  const json& property = firstOf(b, root, "volumeProperties", "the file");
  const json& comp = firstOf(b, property, "components", "volumeProperties[0]");
  const std::string where = "volumeProperties[0].components[0]";
  auto points = [&](const std::string& key) -> const json& {
    const json& list = member(b, member(b, comp, key, where), "points", where + "." + key);
    if (!list.is_array()) b.fail(where + "." + key + ".points must be an array");
    return list;
  };
  auto num = [&](const json& p, const char* key, double fallback, const std::string& w) {
    return p.is_object() && p.contains(key) ? jsonNumber(b, p.at(key), w + "." + key) : fallback;
  };
  for (const json& p : points("rgbTransferFunction")) {
    const std::string w = where + ".rgbTransferFunction.points";
    const json& c = member(b, p, "color", w);
    if (!c.is_array() || c.size() != 3) b.fail(w + ".color must be [r, g, b]");
    b.color(jsonNumber(b, member(b, p, "x", w), w + ".x"),
            {jsonNumber(b, c[0], w), jsonNumber(b, c[1], w), jsonNumber(b, c[2], w)}, w);
    b.shape(num(p, "midpoint", 0.5, w), num(p, "sharpness", 0.0, w));
  }
  b.flushShapes("rgbTransferFunction");
  for (const json& p : points("scalarOpacity")) {
    const std::string w = where + ".scalarOpacity.points";
    b.opacity(jsonNumber(b, member(b, p, "x", w), w + ".x"), jsonNumber(b, member(b, p, "y", w), w + ".y"), w);
    b.shape(num(p, "midpoint", 0.5, w), num(p, "sharpness", 0.0, w));
  }
  b.flushShapes("scalarOpacity");
  bool gradient_off = comp.contains("disableGradientOpacity") && comp.at("disableGradientOpacity") == true;
  if (comp.contains("gradientOpacity") && !gradient_off) {
    std::vector<double> alphas;
    for (const json& p : points("gradientOpacity")) alphas.push_back(num(p, "y", 1.0, where + ".gradientOpacity.points"));
    b.gradientOpacity(alphas, "gradientOpacity");
  }
  if (comp.contains("scalarOpacityUnitDistance")) {
    double unit = jsonNumber(b, comp.at("scalarOpacityUnitDistance"), where + ".scalarOpacityUnitDistance");
    if (unit > 0) b.contents().tf.unit_distance = unit;  // the same notion as tf.unit_distance
  }
  if (property.contains("interpolationType") && property.at("interpolationType") != "linear")
    b.warn("interpolationType " + jsonText(property.at("interpolationType")) +
           " is a render setting in voxray (render.interpolation)");
  const json kNoLight = json::object();
  const json& light = comp.contains("lighting") ? comp.at("lighting") : kNoLight;
  b.shading(comp.contains("shade") && comp.at("shade") == true, num(light, "ambient", 0.1, "lighting"),
            num(light, "diffuse", 0.7, "lighting"), num(light, "specular", 0.2, "lighting"),
            num(light, "specularPower", 10.0, "lighting"));
  return b.finish();
}

// --- ImageVis3D .1dt: N, then N lines "r g b a" --------------------------------------------

TfFileContents read1dt(const std::filesystem::path& file, std::optional<glm::dvec2> range) {
  TfBuilder b(file);
  std::ifstream in(file);
  if (!in) b.fail("cannot open");
  std::string token;
  auto next = [&](const std::string& what) {
    if (!(in >> token)) return false;
    char* end = nullptr;
    double d = std::strtod(token.c_str(), &end);
    if (end == token.c_str() || *end != '\0') b.fail(what + ": '" + token + "' is not a number");
    b.finite(d, what);
    return true;
  };
  if (!next("the entry count")) b.fail("is empty; a .1dt file starts with its number of entries");
  double n = std::strtod(token.c_str(), nullptr);
  if (n != std::floor(n) || n < 2 || n > 1 << 24) b.fail("the entry count " + token + " must be a whole number from 2 to 16777216");
  const std::size_t count = std::size_t(n);
  // Entry i at lo + i (hi - lo) / (N - 1): for 8-bit data and 256 entries, entry i is value i.
  glm::dvec2 span = range.value_or(glm::dvec2(0.0, double(count - 1)));
  for (std::size_t i = 0; i < count; ++i) {
    double rgba[4];
    for (double& c : rgba) {
      std::string where = "entry " + std::to_string(i + 1);
      if (!next(where))
        b.fail("says " + std::to_string(count) + " entries but ends after " + std::to_string(i));
      c = std::strtod(token.c_str(), nullptr);
    }
    double v = span[0] + (span[1] - span[0]) * double(i) / double(count - 1);
    b.color(v, {rgba[0], rgba[1], rgba[2]}, "entry " + std::to_string(i + 1));
    b.opacity(v, rgba[3], "entry " + std::to_string(i + 1));
  }
  if (in >> token) b.warn("text after the " + std::to_string(count) + " entries is ignored");
  return b.finish();
}

}  // namespace

TfFormat transferFunctionFormat(const std::filesystem::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  if (ext == ".1dt") return TfFormat::imagevis_1dt;
  if (ext == ".xml") return TfFormat::slicer_xml;
  if (ext != ".json")
    throw fileError(file.string(), "unknown transfer function format '" + ext +
                                       "' (expected .json: voxray or ParaView or Slicer .vp.json; .xml: Slicer "
                                       "presets.xml; .1dt: ImageVis3D)");
  json root = readJsonFile(file);
  if (root.is_object() && root.contains("volumeProperties")) return TfFormat::slicer_json;
  if (root.is_object() && root.contains("tf")) return TfFormat::voxray;
  if (root.is_array() || (root.is_object() && (root.contains("RGBPoints") || root.contains("IndexedColors"))))
    return TfFormat::paraview;
  throw fileError(file.string(), "not a transfer function voxray knows: expected a voxray preset ('tf'), a ParaView "
                                 "colour map ('RGBPoints') or a Slicer volume property ('volumeProperties')");
}

TfFileContents readTransferFunctionFile(const std::filesystem::path& file, const std::string& name,
                                        std::optional<glm::dvec2> range) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(file, ec))
    throw fileError(file.string(), std::filesystem::exists(file, ec) ? "is not a file" : "no such file");
  TfFormat format = transferFunctionFormat(file);
  if (!name.empty() && (format == TfFormat::voxray || format == TfFormat::slicer_json || format == TfFormat::imagevis_1dt))
    throw fileError(file.string(), "tf.name '" + name + "' given, but this kind of file holds one transfer function");
  switch (format) {
    case TfFormat::voxray: return readVoxray(file, readJsonFile(file));
    case TfFormat::paraview: return readParaView(file, readJsonFile(file), name);
    case TfFormat::slicer_xml: return readSlicerXml(file, name);
    case TfFormat::slicer_json: return readSlicerJson(file, readJsonFile(file));
    case TfFormat::imagevis_1dt: return read1dt(file, range);
  }
  return {};
}

std::vector<std::string> transferFunctionNames(const std::filesystem::path& file) {
  std::vector<std::string> names;
  switch (transferFunctionFormat(file)) {
    case TfFormat::paraview:
      for (const json& m : paraViewMaps(readJsonFile(file))) names.push_back(paraViewName(m));
      break;
    case TfFormat::slicer_xml: {
      pugi::xml_document doc = loadXml(file);
      for (const auto& n : slicerProperties(doc)) names.push_back(n.attribute("name").as_string());
      break;
    }
    default: break;
  }
  return names;
}

void writeTransferFunctionFile(const TransferFunctionDesc& tf, glm::dvec2 data_range, const std::filesystem::path& file,
                               const std::string& name, int samples) {
  VOXRAY_CHECK(tf.type != TfType::preset && tf.type != TfType::file && samples >= 2);
  std::string ext = file.extension().string();
  if (ext != ".json" && ext != ".1dt")
    throw fileError(file.string(), "a transfer function is saved as .json (ParaView) or .1dt (ImageVis3D)");
  const TransferFunctionDesc w = applyWindowLevel(tf, data_range);
  const TransferTable table = bakeTransferFunction(w, data_range);
  auto sampleAt = [&](int i) {
    double v = double(table.lo) + (double(table.hi) - double(table.lo)) * double(i) / double(samples - 1);
    return std::pair(v, table.lookup(float(v)));
  };
  std::ostringstream text;
  if (ext == ".1dt") {
    text << samples << "\n";
    char line[96];
    for (int i = 0; i < samples; ++i) {
      glm::vec4 c = sampleAt(i).second;
      std::snprintf(line, sizeof line, "%.9g %.9g %.9g %.9g\n", c.r, c.g, c.b, c.a);
      text << line;
    }
  } else {
    json rgb = json::array(), alpha = json::array();
    if (w.type == TfType::points) {
      TransferFunctionDesc p = w;
      fillDefaultPoints(p, data_range);
      for (const auto& c : p.color_points) rgb.insert(rgb.end(), {c[0], c[1], c[2], c[3]});
      for (const auto& a : p.opacity_points) alpha.insert(alpha.end(), {a[0], a[1], 0.5, 0.0});
    } else {
      for (int i = 0; i < samples; ++i) {
        auto [v, c] = sampleAt(i);
        rgb.insert(rgb.end(), {v, double(c.r), double(c.g), double(c.b)});
        alpha.insert(alpha.end(), {v, double(c.a), 0.5, 0.0});
      }
    }
    json map = {{"Name", name}, {"Creator", "voxray"}, {"ColorSpace", "RGB"}, {"RGBPoints", rgb}, {"Points", alpha}};
    text << json::array({map}).dump(1) << "\n";
  }
  writeTextFileAtomic(file, text.str());
}

}  // namespace voxray
