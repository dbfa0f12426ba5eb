// End-to-end tests of the voxray executable: example scenes, --stats, and bad input
// that must give one error line, the right exit code, and no output file.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <algorithm>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/png_io.h"
#include "test_support.h"
#include "io_test_support.h"

namespace fs = std::filesystem;

namespace {

using voxray::test::CommandResult;
using voxray::test::slurp;

class Cli : public voxray::test::ScratchDirTest {
 protected:
  Cli() : ScratchDirTest("voxray_cli_") {}

  CommandResult voxray(const std::string& args) const { return ::voxray::test::runVoxray(args, dir_); }

  // A failing command: the expected exit code, exactly one "voxray: error:" line that
  // mentions `needle`, and no output image.
  void expectFailure(const std::string& args, int code, const std::string& needle) const {
    fs::path png = dir_ / "out.png";
    CommandResult r = voxray(args);
    EXPECT_EQ(r.exit_code, code) << args << "\n" << r.err;
    EXPECT_EQ(r.err.rfind("voxray: error: ", 0), 0u) << r.err;
    EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
    EXPECT_NE(r.err.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.err;
    EXPECT_FALSE(fs::exists(png)) << args;
    for (const auto& e : fs::directory_iterator(dir_))
      EXPECT_EQ(e.path().filename().string().find(".out.png.tmp"), std::string::npos) << "temporary file left behind";
  }

};

const std::string kSample = std::string(VOXRAY_SOURCE_DIR) + "/data/lidc2-chest-ct.nrrd";

}  // namespace

TEST_F(Cli, InfoJsonDescribesTheBundledSample) {
  CommandResult r = voxray("info '" + kSample + "' --json");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["dims"], nlohmann::json({256, 256, 133}));
  EXPECT_EQ(j["type"], "uint8");
  EXPECT_DOUBLE_EQ(j["spacing"][0].get<double>(), 1.40625);
  EXPECT_DOUBLE_EQ(j["spacing"][2].get<double>(), 2.5);
  EXPECT_EQ(j["range"], nlohmann::json({0.0, 255.0}));
  EXPECT_DOUBLE_EQ(j["bounds"][1][0].get<double>() - j["bounds"][0][0].get<double>(), 256 * 1.40625);
  EXPECT_EQ(j["direction"], nlohmann::json({{1.0, 0.0, 0.0}, {0.0, 1.0, 0.0}, {0.0, 0.0, 1.0}}));
}

TEST_F(Cli, EveryExampleSceneRendersWithStats) {
  int scenes = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(VOXRAY_SOURCE_DIR) / "examples")) {
    if (entry.path().extension() != ".json" || entry.path().filename().string()[0] == '.') continue;
    ++scenes;
    fs::path png = dir_ / (entry.path().stem().string() + ".png");
    CommandResult r = voxray("render '" + entry.path().string() + "' -o '" + png.string() + "' --size 64x48 --stats");
    ASSERT_EQ(r.exit_code, 0) << entry.path() << ": " << r.err;
    auto stats = nlohmann::json::parse(r.out);
    EXPECT_EQ(stats["width"], 64);
    EXPECT_EQ(stats["height"], 48);
    EXPECT_EQ(stats["renderer"], "cpu");
    EXPECT_GT(stats["samples"].get<double>(), 1000.0) << entry.path();
    EXPECT_GT(stats["threads"].get<int>(), 0);
    EXPECT_GE(stats["ms"].get<double>(), 0.0);
    voxray::Rgba8Image img = voxray::readPng(png);
    EXPECT_EQ(img.width, 64);
    EXPECT_EQ(img.height, 48);
    // Something of the chest is visible in every example.
    int lit = 0;
    for (std::size_t i = 0; i < img.rgba.size(); i += 4) lit += img.rgba[i] + img.rgba[i + 1] + img.rgba[i + 2] > 30;
    EXPECT_GT(lit, 100) << entry.path();
  }
  EXPECT_GE(scenes, 7);
}

TEST_F(Cli, SetOverridesTheSceneAndAcceptsBareStrings) {
  fs::path a = dir_ / "a.png", b = dir_ / "b.png";
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + a.string() + "' --size 32x32 --set render.mode=mip").exit_code, 0);
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + b.string() + "' --size 32x32 --set 'render.mode=\"mip\"'").exit_code, 0);
  EXPECT_EQ(slurp(a), slurp(b));
  CommandResult r = voxray("render '" + kSample + "' -o '" + a.string() + "' --size 32x32 --set render.mode=composite --stats");
  EXPECT_NE(slurp(a), slurp(b));
  EXPECT_NE(r.out.find("\"mode\":\"composite\""), std::string::npos) << r.out;
}

TEST_F(Cli, ThreadCountDoesNotChangeThePicture) {
  fs::path a = dir_ / "a.png", b = dir_ / "b.png";
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + a.string() + "' --size 48x48 --threads 1").exit_code, 0);
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + b.string() + "' --size 48x48 --threads 2").exit_code, 0);
  EXPECT_EQ(slurp(a), slurp(b));
}

TEST_F(Cli, MissingFile) {
  expectFailure("render '" + (dir_ / "nope.nrrd").string() + "' -o '" + (dir_ / "out.png").string() + "'", 1, "nope.nrrd");
}

TEST_F(Cli, TruncatedFile) {
  std::string gz = slurp(kSample);
  std::string path = write("truncated.nrrd", gz.substr(0, gz.size() / 2));
  expectFailure("render '" + path + "' -o '" + (dir_ / "out.png").string() + "'", 1, "truncated.nrrd");
}

TEST_F(Cli, HeaderThatLiesAboutItsSize) {
  std::string path = write("lies.nrrd",
                           "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 64 64 64\nencoding: raw\n\n" + std::string(1000, 'x'));
  expectFailure("render '" + path + "' -o '" + (dir_ / "out.png").string() + "'", 1, "lies.nrrd");
}

TEST_F(Cli, AbsurdDimensions) {
  std::string path = write("huge.nrrd",
                           "NRRD0004\ntype: float\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n" +
                               std::string(1000, 'x'));
  expectFailure("render '" + path + "' -o '" + (dir_ / "out.png").string() + "'", 1, "huge.nrrd");
}

TEST_F(Cli, UnknownSceneKeyInAFile) {
  std::string scene = write("scene.json", R"({"volume": {"path": ")" + kSample + R"("}, "render": {"stepp": 0.5}})");
  expectFailure("render '" + scene + "' -o '" + (dir_ / "out.png").string() + "'", 1, "render.stepp");
}

TEST_F(Cli, UnknownSceneKeyInASet) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set shading.enable=true", 1,
                "shading.enable");
}

TEST_F(Cli, BadSetValue) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set render.step=fast", 1,
                "render.step");
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set render.mode=sideways", 1,
                "render.mode");
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set render.step", 1, "KEY=VALUE");
}

TEST_F(Cli, BadJsonScene) {
  std::string scene = write("broken.json", "{\"volume\": {\"path\": ");
  expectFailure("render '" + scene + "' -o '" + (dir_ / "out.png").string() + "'", 1, "broken.json");
}

TEST_F(Cli, BadUsageExitsWithTwo) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --no-such-flag", 2, "no-such-flag");
  expectFailure("render '" + kSample + "'", 2, "--output");
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --size 12", 1, "--size");
}

TEST_F(Cli, UnwritableOutputFolder) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "no-such-dir" / "out.png").string() + "' --size 8x8", 1,
                "no-such-dir");
}

TEST_F(Cli, FailedRenderKeepsAnExistingOutput) {
  fs::path png = dir_ / "keep.png";
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + png.string() + "' --size 16x16").exit_code, 0);
  std::string before = slurp(png);
  CommandResult r = voxray("render '" + kSample + "' -o '" + png.string() + "' --set render.mode=bogus");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_EQ(slurp(png), before);
}

TEST_F(Cli, PresetsListsEveryShippedPresetFile) {
  CommandResult text = voxray("presets");
  CommandResult js = voxray("presets --json");
  ASSERT_EQ(text.exit_code, 0) << text.err;
  ASSERT_EQ(js.exit_code, 0) << js.err;
  nlohmann::json list = nlohmann::json::parse(js.out);
  int files = 0;
  for (const auto& entry : fs::directory_iterator(fs::path(VOXRAY_SOURCE_DIR) / "presets")) {
    if (entry.path().extension() != ".json") continue;
    ++files;
    std::string name = entry.path().stem().string();
    EXPECT_NE(("\n" + text.out).find("\n" + name + " "), std::string::npos) << name << " missing from:\n" << text.out;
    EXPECT_TRUE(std::any_of(list.begin(), list.end(), [&](const nlohmann::json& p) {
      return p["name"] == name && !p["description"].get<std::string>().empty();
    })) << name;
  }
  EXPECT_EQ(int(list.size()), files);
}

TEST_F(Cli, ParaViewTfFileRendersLikeTheSamePointsAndWarnsOnStderr) {
  std::string tf = write("chest.json", R"([{"Name": "chest", "NanColor": [1, 0, 0],
    "RGBPoints": [0, 0, 0, 0, 90, 0.85, 0.35, 0.25, 255, 1, 1, 1],
    "Points": [0, 0, 0.5, 0, 60, 0.02, 0.5, 0, 200, 0.6, 0.5, 0]}])");
  fs::path a = dir_ / "file.png", b = dir_ / "points.png";
  const std::string base = "render '" + kSample + "' --size 48x40 --renderer cpu ";
  CommandResult r = voxray(base + "-o '" + a.string() + "' --set tf.type=file --set 'tf.file=" + tf + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "voxray: warning: " + tf + ": NanColor is not used (voxray has no colour for NaN values)\n");
  r = voxray(base + "-o '" + b.string() + "' --set 'tf.color_points=[[0,0,0,0],[90,0.85,0.35,0.25],[255,1,1,1]]'" +
             " --set 'tf.opacity_points=[[0,0],[60,0.02],[200,0.6]]'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(slurp(a), slurp(b)) << "the same TF through a file and through points";
  // info on a scene that names the file prints the same warning.
  std::string scene = write("scene.json", nlohmann::json({{"volume", {{"path", kSample}}},
                                                          {"tf", {{"type", "file"}, {"file", "chest.json"}}}}).dump());
  r = voxray("info '" + scene + "'");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err, "voxray: warning: " + tf + ": NanColor is not used (voxray has no colour for NaN values)\n");
}

TEST_F(Cli, BadTfFileIsOneErrorNamingIt) {
  std::string tf = write("bad.1dt", "3\n0 0 0 0\n");
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set tf.type=file --set 'tf.file=" + tf +
                    "'",
                1, tf + ": says 3 entries but ends after 1");
}
