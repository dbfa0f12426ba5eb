// Transfer functions from other programs' files (ParaView JSON, Slicer presets.xml and
// .vp.json, ImageVis3D .1dt), the writers, window/level, and the shipped presets.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/transfer_function.h"
#include "io/scene_file.h"
#include "io/tf_formats.h"
#include "test_support.h"

using namespace voxray;
namespace fs = std::filesystem;

namespace {

class TfFiles : public test::ScratchDirTest {
 protected:
  TfFiles() : ScratchDirTest("voxray_tf_") {}

  // The message of the Error that reading `file` throws ("" when it reads).
  static std::string readError(const fs::path& file, const std::string& name = "") {
    try {
      readTransferFunctionFile(file, name);
    } catch (const Error& e) {
      return e.what();
    }
    return "";
  }
  static bool hasWarning(const TfFileContents& c, const std::string& needle) {
    for (const auto& w : c.warnings)
      if (w.find(needle) != std::string::npos) return true;
    return false;
  }
};

using Points4 = std::vector<glm::dvec4>;
using Points2 = std::vector<glm::dvec2>;

const char* kParaView = R"([
  {"Name": "first", "ColorSpace": "RGB", "RGBPoints": [0, 0, 0, 0, 100, 1, 0.5, 0.25],
   "Points": [0, 0, 0.5, 0, 100, 0.8, 0.5, 0]},
  {"Name": "second", "ColorSpace": "HSV", "NanColor": [1, 1, 0], "AnnotatedValues": ["a"],
   "RGBPoints": [-1, 0.2, 0.3, 0.4, 1, 0.9, 0.8, 0.7], "Points": [-1, 0.1, 0.3, 0.5, 1, 0.9, 0.5, 0]}
])";

}  // namespace

TEST_F(TfFiles, ParaViewPointsAndNamesAreRead) {
  fs::path f = write("maps.json", kParaView);
  EXPECT_EQ(transferFunctionFormat(f), TfFormat::paraview);
  EXPECT_EQ(transferFunctionNames(f), (std::vector<std::string>{"first", "second"}));
  TfFileContents c = readTransferFunctionFile(f, "first");
  EXPECT_EQ(c.tf.type, TfType::points);
  EXPECT_EQ(c.tf.color_points, (Points4{{0, 0, 0, 0}, {100, 1, 0.5, 0.25}}));
  EXPECT_EQ(c.tf.opacity_points, (Points2{{0, 0}, {100, 0.8}}));
  EXPECT_TRUE(c.warnings.empty()) << c.warnings.front();
}

TEST_F(TfFiles, ParaViewWarnsAboutWhatVoxrayCannotUse) {
  fs::path f = write("maps.json", kParaView);
  TfFileContents c = readTransferFunctionFile(f, "second");
  EXPECT_EQ(c.tf.color_points, (Points4{{-1, 0.2, 0.3, 0.4}, {1, 0.9, 0.8, 0.7}}));
  EXPECT_EQ(c.tf.opacity_points, (Points2{{-1, 0.1}, {1, 0.9}}));
  EXPECT_TRUE(hasWarning(c, "ColorSpace 'HSV' is interpolated in RGB here"));
  EXPECT_TRUE(hasWarning(c, "1 point(s) have a midpoint"));
  EXPECT_TRUE(hasWarning(c, "NanColor"));
  EXPECT_TRUE(hasWarning(c, "AnnotatedValues"));
  for (const auto& w : c.warnings) EXPECT_EQ(w.rfind(f.string() + ": ", 0), 0u) << w;
}

TEST_F(TfFiles, ParaViewLabAndDivergingMapsAreResampledIntoRgbPoints) {
  fs::path f = write("spaces.json", R"([
    {"Name": "lab", "ColorSpace": "Lab", "RGBPoints": [0, 0, 0, 0, 1, 1, 1, 1]},
    {"Name": "div", "ColorSpace": "Diverging", "RGBPoints": [-1, 0.23, 0.3, 0.75, 1, 0.7, 0.02, 0.15]}])");
  TfFileContents lab = readTransferFunctionFile(f, "lab");
  ASSERT_EQ(lab.tf.color_points.size(), 33u);
  EXPECT_EQ(lab.tf.color_points.front(), glm::dvec4(0, 0, 0, 0));
  EXPECT_EQ(lab.tf.color_points.back(), glm::dvec4(1, 1, 1, 1));
  // Halfway in Lab is L* = 50: Y = (66/116)^3, sRGB 1.055 Y^(1/2.4) - 0.055 = 0.4663.
  const glm::dvec4 mid = lab.tf.color_points[16];
  const double grey = 1.055 * std::pow(std::pow(66.0 / 116.0, 3.0), 1.0 / 2.4) - 0.055;
  EXPECT_DOUBLE_EQ(mid[0], 0.5);
  for (int c = 1; c < 4; ++c) EXPECT_NEAR(mid[c], grey, 1e-3) << c;
  EXPECT_TRUE(hasWarning(lab, "ColorSpace 'Lab' is resampled, 32 RGB points per segment"));
  // A cool blue to a warm red (both M < 88) through Msh passes an unsaturated white of
  // L* = 88 at the middle: sRGB 1.055 ((88 + 16) / 116)^(3/2.4) - 0.055.
  TfFileContents div = readTransferFunctionFile(f, "div");
  ASSERT_EQ(div.tf.color_points.size(), 33u);
  const glm::dvec4 white = div.tf.color_points[16];
  EXPECT_DOUBLE_EQ(white[0], 0.0);
  EXPECT_NEAR(white[1], white[2], 2e-3);
  EXPECT_NEAR(white[2], white[3], 2e-3);
  EXPECT_NEAR(white[1], 1.055 * std::pow(std::pow(104.0 / 116.0, 3.0), 1.0 / 2.4) - 0.055, 2e-3);
  EXPECT_GT(div.tf.color_points[8][3], div.tf.color_points[8][1]) << "bluish on the blue half";
  EXPECT_GT(div.tf.color_points[24][1], div.tf.color_points[24][3]) << "reddish on the red half";
}

TEST_F(TfFiles, ParaViewSingleMapWithoutOpacityGetsARampOverItsColours) {
  fs::path f = write("one.json", R"({"RGBPoints": [10, 1, 0, 0, 20, 0, 0, 1]})");
  TfFileContents c = readTransferFunctionFile(f, "");
  EXPECT_EQ(c.tf.opacity_points, (Points2{{10, 0}, {20, 1}}));
}

TEST_F(TfFiles, NamesMustMatchAndAreListed) {
  fs::path f = write("maps.json", kParaView);
  std::string e = readError(f, "third");
  EXPECT_NE(e.find(f.string() + ": no transfer function named 'third'"), std::string::npos) << e;
  EXPECT_NE(e.find("'first', 'second'"), std::string::npos) << e;
  e = readError(f);
  EXPECT_NE(e.find("choose one with tf.name"), std::string::npos) << e;
}

TEST_F(TfFiles, SlicerPresetsXmlIsReadByName) {
  fs::path f = write("presets.xml", R"(<?xml version="1.0"?>
<VolumeProperties>
  <VolumeProperty name="Flat" interpolation="1" shade="0" colorTransfer="8 0 0 0 0 255 1 1 1"
    scalarOpacity="4 0 0 255 1" gradientOpacity="4 0 1 255 1"/>
  <VolumeProperty name="Shiny" interpolation="1" shade="1" ambient="0.1" diffuse="0.9" specular="0.2"
    specularPower="10" colorTransfer="12 -1000 0.3 0.3 1 0 1 0 0 1000 1 1 1"
    scalarOpacity="6 -1000 0 0 0.5 1000 1" gradientOpacity="4 0 0 100 1"/>
</VolumeProperties>)");
  EXPECT_EQ(transferFunctionNames(f), (std::vector<std::string>{"Flat", "Shiny"}));
  TfFileContents flat = readTransferFunctionFile(f, "Flat");
  EXPECT_EQ(flat.tf.color_points, (Points4{{0, 0, 0, 0}, {255, 1, 1, 1}}));
  EXPECT_EQ(flat.tf.opacity_points, (Points2{{0, 0}, {255, 1}}));
  EXPECT_TRUE(flat.warnings.empty()) << "a constant-1 gradient opacity and no shading need no warning";
  TfFileContents shiny = readTransferFunctionFile(f, "Shiny");
  EXPECT_EQ(shiny.tf.color_points, (Points4{{-1000, 0.3, 0.3, 1}, {0, 1, 0, 0}, {1000, 1, 1, 1}}));
  EXPECT_EQ(shiny.tf.opacity_points, (Points2{{-1000, 0}, {0, 0.5}, {1000, 1}}));
  EXPECT_TRUE(hasWarning(shiny, "gradientOpacity is not the constant 1"));
  EXPECT_TRUE(hasWarning(shiny, "shading.enabled=true shading.ambient=0.1 shading.diffuse=0.9 shading.specular=0.2 "
                                "shading.shininess=10"));
}

TEST_F(TfFiles, SlicerXmlCountsAreChecked) {
  fs::path f = write("bad.xml", R"(<VolumeProperties><VolumeProperty name="A"
    colorTransfer="8 0 0 0 0 255 1 1" scalarOpacity="4 0 0 255 1"/></VolumeProperties>)");
  std::string e = readError(f, "A");
  EXPECT_NE(e.find(f.string() + ": VolumeProperty 'A' colorTransfer says 8 values but holds 7"), std::string::npos) << e;
  f = write("groups.xml", R"(<VolumeProperties><VolumeProperty name="A"
    colorTransfer="6 0 0 0 0 255 1" scalarOpacity="4 0 0 255 1"/></VolumeProperties>)");
  EXPECT_NE(readError(f, "A").find("groups of 4"), std::string::npos);
  f = write("nan.xml", R"(<VolumeProperties><VolumeProperty name="A"
    colorTransfer="4 0 nan 0 0" scalarOpacity="4 0 0 255 1"/></VolumeProperties>)");
  EXPECT_NE(readError(f, "A").find("not a finite number"), std::string::npos) << readError(f, "A");
  f = write("broken.xml", "<VolumeProperties><VolumeProperty");
  EXPECT_NE(readError(f).find(f.string() + ": invalid XML"), std::string::npos);
}

TEST_F(TfFiles, SlicerVpJsonMapsPointsUnitDistanceAndReportsTheRest) {
  fs::path f = write("ct.vp.json", R"({"@schema": "x", "volumeProperties": [{"effectiveRange": [-1024, 3071],
    "interpolationType": "linear", "components": [{"shade": true,
      "lighting": {"ambient": 0.2, "diffuse": 0.8, "specular": 0.1, "specularPower": 20},
      "scalarOpacityUnitDistance": 2.5,
      "rgbTransferFunction": {"points": [{"x": -1000, "color": [0, 0, 0], "midpoint": 0.5, "sharpness": 0},
                                         {"x": 500, "color": [1, 0.9, 0.8], "midpoint": 0.25, "sharpness": 0}]},
      "scalarOpacity": {"points": [{"x": -1000, "y": 0, "midpoint": 0.5, "sharpness": 0},
                                   {"x": 500, "y": 0.7, "midpoint": 0.5, "sharpness": 0}]},
      "gradientOpacity": {"points": [{"x": 0, "y": 0.2, "midpoint": 0.5, "sharpness": 0},
                                     {"x": 100, "y": 1, "midpoint": 0.5, "sharpness": 0}]}}]}]})");
  EXPECT_EQ(transferFunctionFormat(f), TfFormat::slicer_json);
  TfFileContents c = readTransferFunctionFile(f, "");
  EXPECT_EQ(c.tf.color_points, (Points4{{-1000, 0, 0, 0}, {500, 1, 0.9, 0.8}}));
  EXPECT_EQ(c.tf.opacity_points, (Points2{{-1000, 0}, {500, 0.7}}));
  EXPECT_EQ(c.tf.unit_distance, 2.5);
  EXPECT_TRUE(hasWarning(c, "gradientOpacity is not the constant 1"));
  EXPECT_TRUE(hasWarning(c, "rgbTransferFunction: 1 point(s) have a midpoint"));
  EXPECT_TRUE(hasWarning(c, "shading.ambient=0.2 shading.diffuse=0.8 shading.specular=0.1 shading.shininess=20"));
}

TEST_F(TfFiles, ImageVis1dtSpansZeroToNMinusOneOrTheRange) {
  fs::path f = write("t.1dt", "3\n0 0 0 0\n0.5 0.25 1 0.5\n1 1 1 1\n");
  TfFileContents c = readTransferFunctionFile(f, "");
  EXPECT_EQ(c.tf.color_points, (Points4{{0, 0, 0, 0}, {1, 0.5, 0.25, 1}, {2, 1, 1, 1}}));
  EXPECT_EQ(c.tf.opacity_points, (Points2{{0, 0}, {1, 0.5}, {2, 1}}));
  c = readTransferFunctionFile(f, "", glm::dvec2(-100, 300));
  EXPECT_EQ(c.tf.opacity_points, (Points2{{-100, 0}, {100, 0.5}, {300, 1}}));
}

TEST_F(TfFiles, BadInputGivesOneClearErrorNamingTheFile) {
  auto expectError = [&](const fs::path& f, const std::string& needle) {
    std::string e = readError(f);
    EXPECT_EQ(e.rfind(f.string() + ": ", 0), 0u) << e;
    EXPECT_NE(e.find(needle), std::string::npos) << e;
  };
  expectError(dir_ / "missing.json", "no such file");
  expectError(dir_, "is not a file");
  expectError(write("huge.xml", R"(<VolumeProperties><VolumeProperty name="A"
    colorTransfer="1e30 0 0 0 0" scalarOpacity="2 0 0"/></VolumeProperties>)"), "says 1e+30 values but holds 4");
  expectError(write("unnamed.json", R"([{"RGBPoints": [0, 0, 0, 0]}, {"RGBPoints": [1, 1, 1, 1]}])"),
              "transfer function 1 of 2 has no name");
  expectError(write("twins.json", R"([{"Name": "a", "RGBPoints": [0, 0, 0, 0]}, {"Name": "a", "RGBPoints": [1, 1, 1, 1]}])"),
              "two transfer functions named 'a'");
  expectError(write("bad.json", "[{\"RGBPoints\": [0, 1, 1,"), "invalid JSON");
  expectError(write("short.1dt", "4\n0 0 0 0\n1 1 1 1\n"), "says 4 entries but ends after 2");
  expectError(write("nan.1dt", "2\n0 0 0 0\nnan 1 1 1\n"), "not a finite number");
  expectError(write("word.1dt", "2\n0 0 0 0\nred 1 1 1\n"), "'red' is not a number");
  expectError(write("count.json", R"({"RGBPoints": [0, 1, 1]})"), "groups of 4");
  expectError(write("colour.json", R"({"RGBPoints": [0, 2, 1, 1]})"), "outside [0, 1]");
  expectError(write("other.json", R"({"hello": 1})"), "not a transfer function voxray knows");
  expectError(write("tf.png", "x"), "unknown transfer function format");
}

TEST_F(TfFiles, VoxrayPresetFilesReadAnywhereAndOneTfFormatsTakeNoName) {
  fs::path f = write("mine.json", R"({"description": "two points", "tf": {"opacity_points": [[0, 0], [10, 0.5]]}})");
  EXPECT_EQ(transferFunctionFormat(f), TfFormat::voxray);
  TfFileContents c = readTransferFunctionFile(f, "");
  EXPECT_EQ(c.description, "two points");
  EXPECT_EQ(c.tf.opacity_points, (Points2{{0, 0}, {10, 0.5}}));
  EXPECT_NE(readError(f, "x").find("holds one transfer function"), std::string::npos);
  fs::path nested = write("nested.json", R"({"tf": {"type": "preset", "preset": "ct-8bit"}})");
  EXPECT_NE(readError(nested).find("may not name another preset"), std::string::npos);
  TransferFunctionDesc tf;
  try {
    writeTransferFunctionFile(tf, {0, 1}, dir_ / "out.txt");
    FAIL();
  } catch (const Error& e) {
    EXPECT_EQ(std::string(e.what()).rfind((dir_ / "out.txt").string() + ": ", 0), 0u) << e.what();
  }
}

TEST_F(TfFiles, ParaViewWriteThenReadGivesTheSamePoints) {
  TransferFunctionDesc tf;
  tf.color_points = {{-1000.25, 0, 0.1, 0.2}, {40.5, 0.9, 0.45, 0.35}, {3071, 1, 1, 1}};
  tf.opacity_points = {{-1000.25, 0}, {200, 0.1}, {400.125, 0.6}};
  fs::path f = dir_ / "out.json";
  writeTransferFunctionFile(tf, {-1024, 3071}, f, "mine");
  TfFileContents c = readTransferFunctionFile(f, "mine");
  EXPECT_EQ(c.tf.color_points, tf.color_points);
  EXPECT_EQ(c.tf.opacity_points, tf.opacity_points);
  EXPECT_TRUE(c.warnings.empty());
  EXPECT_FALSE(fs::exists(dir_ / "out.json.tmp"));
}

TEST_F(TfFiles, WritersSampleBandsAndKeepThe1dtTable) {
  TransferFunctionDesc tf;
  tf.type = TfType::bands;
  tf.bands.thresholds = {100};
  tf.bands.colors = {{0, 0, 0, 0}, {1, 0.5, 0.25, 0.75}};
  tf.range = glm::dvec2(0, 255);
  const glm::dvec2 data(0, 255);
  TransferTable baked = bakeTransferFunction(tf, data);
  for (const char* name : {"bands.1dt", "bands.json"}) {
    fs::path f = dir_ / name;
    writeTransferFunctionFile(tf, data, f, "bands", 256);
    TfFileContents c = readTransferFunctionFile(f, "", tf.range);
    ASSERT_EQ(c.tf.color_points.size(), 256u) << name;
    for (std::size_t i = 0; i < 256; ++i) {
      // Sample i lies at value i, so the read table gives back the baked entries there.
      glm::vec4 want = baked.lookup(float(i));
      EXPECT_DOUBLE_EQ(c.tf.color_points[i][0], double(i)) << name;
      EXPECT_NEAR(c.tf.color_points[i][1], want.r, 1e-7) << name << " " << i;
      EXPECT_NEAR(c.tf.opacity_points[i][1], want.a, 1e-7) << name << " " << i;
    }
  }
}

TEST(WindowLevel, ASpanBeyondFloatsIsAnErrorNotACrash) {
  // The table's span is held in 32-bit floats: a window of 1e308 (or a float64 volume's
  // range of +-1e308) once made every lookup NaN and the occupancy index wild.
  TransferFunctionDesc tf;
  tf.window = 1e308;
  tf.level = 0;
  try {
    bakeTransferFunction(tf, glm::dvec2(0, 255));
    ADD_FAILURE() << "no error for a window of 1e308";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("tf.window"), std::string::npos) << e.what();
  }
  try {
    bakeTransferFunction(TransferFunctionDesc{}, glm::dvec2(-1e308, 1e308));
    ADD_FAILURE() << "no error for a data range of +-1e308";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("the data range"), std::string::npos) << e.what();
  }
  tf.window = 3e38;  // still a float span
  EXPECT_NO_THROW(bakeTransferFunction(tf, glm::dvec2(0, 255)));
}

TEST(WindowLevel, ARampCoversExactlyTheWindow) {
  // A ramp over [0, 1] (its own span), windowed onto W = 400, L = 40: alpha is 0 up to
  // L - W/2 = -160, 1 from L + W/2 = 240, and 0.5 at L.
  TransferFunctionDesc tf;
  tf.color_points = {{0, 0, 0, 0}, {1, 1, 1, 1}};
  tf.opacity_points = {{0, 0}, {1, 1}};
  tf.window = 400;
  tf.level = 40;
  const glm::dvec2 data(-1024, 3071);
  EXPECT_EQ(transferRange(tf, data), glm::dvec2(-160, 240));
  TransferTable t = bakeTransferFunction(tf, data);
  EXPECT_EQ(t.lookup(-1000).a, 0.0f);
  EXPECT_EQ(t.lookup(-160).a, 0.0f);
  EXPECT_NEAR(t.lookup(40).a, 0.5, 1e-6);
  EXPECT_NEAR(t.lookup(140).r, 0.75, 1e-6);
  EXPECT_NEAR(t.lookup(240).a, 1.0, 1e-6);
  EXPECT_NEAR(t.lookup(3000).a, 1.0, 1e-6);
  // The default ramp (no points: over the data range) is stretched the same way.
  TransferFunctionDesc empty;
  empty.window = 400;
  empty.level = 40;
  TransferTable d = bakeTransferFunction(empty, data);
  EXPECT_NEAR(d.lookup(40).a, 0.5, 1e-6);
  EXPECT_EQ(d.lookup(-200).a, 0.0f);
}

TEST(WindowLevel, LutAndBandsMoveFromTheirRangeOntoTheWindow) {
  TransferFunctionDesc bands;
  bands.type = TfType::bands;
  bands.bands.thresholds = {50};  // the middle of the data range [0, 100]
  bands.bands.colors = {{0, 0, 0, 0}, {1, 1, 1, 1}};
  bands.window = 20;
  bands.level = 500;
  TransferFunctionDesc w = applyWindowLevel(bands, {0, 100});
  EXPECT_EQ(w.bands.thresholds, std::vector<double>{500});
  EXPECT_EQ(w.range, glm::dvec2(490, 510));
  EXPECT_FALSE(w.window);

  TransferFunctionDesc lut;
  lut.type = TfType::lut;
  lut.lut_pixels = {{0, 0, 0, 0}, {1, 1, 1, 1}};
  lut.range = glm::dvec2(0, 1);
  lut.window = 100;
  lut.level = 50;
  TransferTable t = bakeTransferFunction(lut, {0, 1});
  EXPECT_NEAR(t.lookup(25).a, 0.25, 1e-6);
}

TEST(WindowLevel, SceneKeysComeInPairsAndRoundTrip) {
  nlohmann::json j = {{"volume", {{"path", "v.nrrd"}}}, {"tf", {{"window", 400}, {"level", 40}}}};
  Scene s = sceneFromJson(j, "s.json", {});
  EXPECT_EQ(s.tf.window, 400.0);
  EXPECT_EQ(s.tf.level, 40.0);
  EXPECT_EQ(sceneToJson(s, {})["tf"]["window"], 400.0);
  nlohmann::json half = {{"volume", {{"path", "v.nrrd"}}}, {"tf", {{"window", 400}}}};
  EXPECT_THROW(sceneFromJson(half, "s.json", {}), Error);
  nlohmann::json negative = {{"volume", {{"path", "v.nrrd"}}}, {"tf", {{"window", -1}, {"level", 0}}}};
  EXPECT_THROW(sceneFromJson(negative, "s.json", {}), Error);
  nlohmann::json file = {{"volume", {{"path", "v.nrrd"}}}, {"tf", {{"type", "file"}}}};
  EXPECT_THROW(sceneFromJson(file, "s.json", {}), Error);
}

TEST_F(TfFiles, SceneTfFileResolvesWithWarningsAndSceneOverrides) {
  write("maps.json", kParaView);
  nlohmann::json j = {{"volume", {{"path", "v.nrrd"}}},
                      {"tf", {{"type", "file"}, {"file", "maps.json"}, {"name", "second"}, {"window", 10}, {"level", 0}}}};
  Scene s = sceneFromJson(j, (dir_ / "s.json").string(), dir_);
  EXPECT_EQ(s.tf.file, dir_ / "maps.json");
  std::vector<std::string> warnings;
  resolveTransferFunction(s.tf, &warnings);
  EXPECT_EQ(s.tf.type, TfType::points);
  EXPECT_EQ(s.tf.color_points.size(), 2u);
  EXPECT_EQ(s.tf.window, 10.0);
  EXPECT_EQ(warnings.size(), 4u);
}

TEST(ShippedPresets, EveryPresetHasADescriptionAndRendersAHuVolume) {
  // A synthetic CT in HU rising along y, the default view direction, from air (-1000) to
  // dense bone (3095) in 65 HU per voxel: every ray crosses every tissue, so each CT preset
  // finds something to show; the 8-bit and MR presets see 0..255 too.
  Volume hu = test::proceduralVolume({8, 64, 8}, [](int, int j, int) { return float(-1000 + j * 65); });
  std::vector<PresetInfo> presets = listPresets();
  for (const char* wanted : {"ct-bone", "ct-soft-tissue", "ct-lung", "ct-muscle", "ct-mip", "ct-angio", "ct-brain",
                             "mr-default", "mr-t1-brain", "mr-t2-brain", "ct-8bit", "ct-hu-bone", "mri-t1"})
    EXPECT_TRUE(std::any_of(presets.begin(), presets.end(), [&](const PresetInfo& p) { return p.name == wanted; }))
        << wanted;
  for (const PresetInfo& p : presets) {
    EXPECT_GT(p.description.size(), 40u) << p.name;
    Scene s;
    s.tf.type = TfType::preset;
    s.tf.preset = p.name;
    std::vector<std::string> warnings;
    ASSERT_NO_THROW(resolveTransferFunction(s.tf, &warnings)) << p.name;
    EXPECT_TRUE(warnings.empty()) << p.name;
    s.image.width = s.image.height = 16;
    s.image.background = glm::dvec4(0.0);
    Image image = test::render(hu, s);
    float alpha = 0;
    for (int y = 0; y < image.height; ++y)
      for (int x = 0; x < image.width; ++x) alpha = std::max(alpha, image.at(x, y).a);
    EXPECT_GT(alpha, 0.0f) << p.name << " shows nothing of -1000..3095 HU";
  }
}
