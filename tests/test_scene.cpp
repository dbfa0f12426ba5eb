// Scene parsing (strict keys, --set), and the baked transfer function.
#include <gtest/gtest.h>

#include <cmath>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/scene.h"
#include "core/transfer_function.h"
#include "io/scene_file.h"

using namespace voxray;
using nlohmann::json;

namespace {
std::string errorOf(const json& j) {
  try {
    sceneFromJson(j, "scene.json", "");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}
}  // namespace

TEST(Scene, DefaultsFollowTheDesign) {
  Scene s = sceneFromJson({{"volume", {{"path", "v.nrrd"}}}}, "scene.json", "/data");
  EXPECT_EQ(s.volume.path, "/data/v.nrrd");
  EXPECT_EQ(s.image.width, 512);
  EXPECT_EQ(s.render.mode, RenderMode::composite);
  EXPECT_DOUBLE_EQ(s.render.step, 0.5);
  EXPECT_TRUE(s.render.jitter);
  EXPECT_DOUBLE_EQ(s.render.early_exit, 0.99);
  EXPECT_DOUBLE_EQ(s.camera.fov_deg, 30.0);
  EXPECT_DOUBLE_EQ(s.shading.ambient, 0.2);
  EXPECT_DOUBLE_EQ(s.shading.diffuse, 0.8);
  EXPECT_DOUBLE_EQ(s.shading.shininess, 32.0);
  EXPECT_TRUE(s.light.headlight);
  EXPECT_EQ(s.clip.space, ClipSpace::texture);
}

TEST(Scene, UnknownKeysAreReportedWithTheirDottedName) {
  EXPECT_NE(errorOf({{"render", {{"stepp", 1}}}}).find("'render.stepp'"), std::string::npos);
  EXPECT_NE(errorOf({{"camra", json::object()}}).find("'camra'"), std::string::npos);
  EXPECT_NE(errorOf({{"tf", {{"bands", {{"thresholds", {1}}, {"colours", json::array()}}}}}}).find("tf.bands.colours"),
            std::string::npos);
  EXPECT_NE(errorOf({{"volume", {{"raw", {{"dims", {2, 2, 2}}, {"typ", "uint8"}}}}}}).find("volume.raw.typ"),
            std::string::npos);
}

TEST(Scene, WrongTypesAndRangesAreRejected) {
  EXPECT_NE(errorOf({{"render", {{"step", "big"}}}}).find("render.step"), std::string::npos);
  EXPECT_NE(errorOf({{"render", {{"step", -1}}}}).find("render.step"), std::string::npos);
  EXPECT_NE(errorOf({{"render", {{"mode", "xray"}}}}).find("expected one of"), std::string::npos);
  EXPECT_NE(errorOf({{"render", {{"jitter", 1}}}}).find("true or false"), std::string::npos);
  EXPECT_NE(errorOf({{"image", {{"width", 0}}}}).find("image.width"), std::string::npos);
  EXPECT_NE(errorOf({{"camera", {{"position", {1, 2}}}}}).find("camera.position"), std::string::npos);
  EXPECT_NE(errorOf({{"tf", {{"type", "bands"}, {"bands", {{"thresholds", {1, 2}}, {"colors", {{0, 0, 0, 0}}}}}}}})
                .find("tf.bands.colors"),
            std::string::npos);
  EXPECT_NE(errorOf({{"light", {{"headlight", false}}}}).find("light.position"), std::string::npos);
  EXPECT_NE(errorOf({{"clip", {{"planes", {{0, 0, 0, 1}}}}}}).find("clip.planes"), std::string::npos);
  EXPECT_NE(errorOf({{"render", {{"step", std::nan("")}}}}).find("render.step"), std::string::npos);
}

TEST(Scene, RoundTripsThroughJson) {
  json in = json::parse(R"({
    "volume": {"path": "vol/v.nrrd"},
    "camera": {"projection": "orthographic", "position": [1, 2, 3], "ortho_height": 50},
    "image": {"width": 320, "height": 200, "background": [0.1, 0.2, 0.3, 0.5]},
    "render": {"mode": "isosurface", "iso_value": 300, "step": 0.25, "frames": 4},
    "tf": {"type": "bands", "bands": {"thresholds": [10, 20], "colors": [[0, 0, 0, 0], [1, 0, 0, 0.5], [1, 1, 1, 1]]}},
    "shading": {"enabled": true, "threshold": 12},
    "light": {"headlight": false, "position": [9, 9, 9], "color": [1, 0.5, 0]},
    "clip": {"planes": [[0, 1, 0, -0.2]], "space": "world"}
  })");
  Scene a = sceneFromJson(in, "in.json", "/scenes");
  json out = sceneToJson(a, "/scenes");
  EXPECT_EQ(out["volume"]["path"], "vol/v.nrrd");
  Scene b = sceneFromJson(out, "out.json", "/scenes");
  EXPECT_EQ(sceneToJson(b, "/scenes"), out);
  EXPECT_EQ(b.render.mode, RenderMode::isosurface);
  EXPECT_EQ(*b.render.iso_value, 300.0);
  EXPECT_EQ(b.tf.bands.colors.size(), 3u);
  EXPECT_EQ(b.clip.space, ClipSpace::world);
  EXPECT_EQ(*b.light.position, glm::dvec3(9, 9, 9));
}

TEST(Scene, SetParsesJsonOrTakesTheBareString) {
  json j = {{"volume", {{"path", "v.nrrd"}}}};
  applySetting(j, "render.mode=mip");
  applySetting(j, "render.step=0.25");
  applySetting(j, "clip.planes=[[0,1,0,-0.5]]");
  applySetting(j, "camera.projection=\"orthographic\"");
  EXPECT_EQ(j["render"]["mode"], "mip");
  EXPECT_EQ(j["render"]["step"], 0.25);
  EXPECT_EQ(j["clip"]["planes"][0][3], -0.5);
  Scene s = sceneFromJson(j, "x", "");
  EXPECT_EQ(s.render.mode, RenderMode::mip);
  EXPECT_EQ(s.camera.projection, Projection::orthographic);
  EXPECT_THROW(applySetting(j, "render.step"), Error);
  EXPECT_THROW(applySetting(j, "=3"), Error);
  EXPECT_THROW(applySetting(j, "render..step=3"), Error);
}

TEST(TransferFunction, PointsInterpolateInDataUnits) {
  TransferFunctionDesc tf;
  tf.color_points = {{100, 1, 0, 0}, {300, 0, 0, 1}};
  tf.opacity_points = {{100, 0.0}, {200, 1.0}};
  TransferTable t = bakeTransferFunction(tf, {0.0, 400.0});
  EXPECT_NEAR(t.lookup(50).r, 1.0, 1e-6);    // constant before the first point
  EXPECT_NEAR(t.lookup(200).r, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(200).b, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(150).a, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(350).a, 1.0, 1e-6);
  EXPECT_NEAR(t.lookup(-1e9f).a, 0.0, 1e-6);  // clamped to the range
}

TEST(TransferFunction, DefaultIsAGreyAndOpacityRampOverTheData) {
  TransferTable t = bakeTransferFunction({}, {-1000.0, 3000.0});
  EXPECT_NEAR(t.lookup(-1000).a, 0.0, 1e-6);
  EXPECT_NEAR(t.lookup(1000).a, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(1000).g, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(3000).r, 1.0, 1e-6);
}

TEST(TransferFunction, BandsAreConstantBetweenThresholds) {
  TransferFunctionDesc tf;
  tf.type = TfType::bands;
  tf.bands.thresholds = {50, 150};
  tf.bands.colors = {{0, 1, 0, 0.1}, {1, 0, 0, 0.5}, {1, 1, 1, 1}};
  TransferTable t = bakeTransferFunction(tf, {0.0, 255.0});
  EXPECT_EQ(t.lookup(10), glm::vec4(0, 1, 0, 0.1f));
  EXPECT_EQ(t.lookup(100), glm::vec4(1, 0, 0, 0.5f));
  EXPECT_EQ(t.lookup(200), glm::vec4(1, 1, 1, 1));
}

TEST(TransferFunction, LutSpansTheRange) {
  TransferFunctionDesc tf;
  tf.type = TfType::lut;
  tf.lut = "lut.png";
  tf.lut_pixels = {{0, 0, 0, 0}, {1, 0, 0, 0.5}, {1, 1, 1, 1}};
  tf.range = glm::dvec2(0.0, 100.0);
  TransferTable t = bakeTransferFunction(tf, {-5.0, 500.0});
  EXPECT_NEAR(t.lookup(50).r, 1.0, 1e-3);
  EXPECT_NEAR(t.lookup(50).a, 0.5, 1e-3);
  EXPECT_NEAR(t.lookup(25).a, 0.25, 1e-3);
  EXPECT_NEAR(t.lookup(100).g, 1.0, 1e-6);
}

TEST(TransferFunction, OpacityCorrectionComposesAcrossSteps) {
  TransferFunctionDesc tf;
  tf.opacity_points = {{0, 0.3}, {1, 0.3}};
  TransferTable t = bakeTransferFunction(tf, {0.0, 1.0});
  TransferTable half = opacityCorrected(t, 0.5, 1.0);
  // Two half steps let through as much as one unit step.
  double a = half.lookup(0.5).a;
  EXPECT_NEAR(1.0 - (1.0 - a) * (1.0 - a), 0.3, 1e-6);
}

TEST(Presets, ShippedPresetsLoadAndBake) {
  std::vector<std::string> names = presetNames();
  for (const char* wanted : {"ct-8bit", "ct-hu-bone", "mri-t1", "ct-8bit-bands"})
    EXPECT_NE(std::find(names.begin(), names.end(), wanted), names.end()) << wanted;
  for (const auto& name : names) {
    TransferFunctionDesc tf;
    tf.type = TfType::preset;
    tf.preset = name;
    ASSERT_NO_THROW(resolveTransferFunction(tf)) << name;
    EXPECT_NE(tf.type, TfType::preset);
    // Over the preset's own span: the HU presets live in [-1350, 1300], the 8-bit ones in [0, 255].
    glm::dvec2 span(0.0, 255.0);
    if (!tf.opacity_points.empty()) span = {tf.opacity_points.front()[0], tf.opacity_points.back()[0]};
    TransferTable t = bakeTransferFunction(tf, span);
    float max_alpha = 0;
    for (const auto& e : t.rgba) max_alpha = std::max(max_alpha, e.a);
    EXPECT_GT(max_alpha, 0.05f) << name;
  }
  TransferFunctionDesc unknown;
  unknown.type = TfType::preset;
  unknown.preset = "no-such-preset";
  try {
    resolveTransferFunction(unknown);
    FAIL();
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("ct-8bit"), std::string::npos) << "lists the known presets";
  }
}
