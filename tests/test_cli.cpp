// End-to-end tests of the voxray executable: example scenes, --stats, and bad input
// that must give one error line, the right exit code, and no output file.
#include <gtest/gtest.h>

#include <sys/wait.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <nlohmann/json.hpp>

#include "io/png_io.h"
#include "test_support.h"

namespace fs = std::filesystem;

namespace {

using voxray::test::CommandResult;
using voxray::test::slurp;

class Cli : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() / ("voxray_cli_" + std::to_string(::getpid()) + "_" +
                                        ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  CommandResult voxray(const std::string& args) const { return voxray::test::runVoxray(args, dir_); }

  // A failing command: the expected exit code, exactly one "voxray: error:" line that
  // mentions `needle`, and no output image.
  void expectFailure(const std::string& args, int code, const std::string& needle) const {
    voxray::test::expectCliFailure(args, dir_, code, needle, dir_ / "out.png");
  }

  std::string write(const std::string& name, const std::string& content) const {
    fs::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }
  fs::path dir_;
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

