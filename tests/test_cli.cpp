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

#include "core/image.h"
#include "io/png_io.h"
#include "test_support.h"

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
    voxray::test::expectCliFailure(args, dir_, code, needle, dir_ / "out.png");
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

// --max-memory: a header claiming more voxels than the budget is refused before anything
// is read or allocated (the 2 GiB it claims are not in the file, yet the message is the
// budget's, not "truncated"); the same file under the default budget is truncated.
TEST_F(Cli, MaxMemoryRefusesAHeaderOverTheBudget) {
  std::string path = write("big.nrrd",
                           "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 1024 1024\nencoding: raw\n\n" +
                               std::string(1000, 'x'));
  const std::string out = "' -o '" + (dir_ / "out.png").string() + "'";
  expectFailure("render '" + path + out + " --max-memory 512M", 1, "big.nrrd");
  CommandResult r = voxray("render '" + path + out + " --max-memory 512M");
  EXPECT_NE(r.err.find("exceed the memory budget of 512.0 MiB"), std::string::npos) << r.err;
  r = voxray("info '" + path + "' --max-memory 1G");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("memory budget of 1.0 GiB"), std::string::npos) << r.err;
  r = voxray("info '" + path + "' --max-memory 4G");
  EXPECT_EQ(r.exit_code, 1);
  EXPECT_NE(r.err.find("truncated"), std::string::npos) << r.err;
  // Within the budget the bundled sample renders.
  EXPECT_EQ(voxray("render '" + kSample + out + " --size 8x8 --max-memory 64M").exit_code, 0);
}

TEST_F(Cli, BadMaxMemoryIsOneErrorLineNamingTheValue) {
  for (const char* bad : {"lots", "0", "1.5G", "12X", "99999999999999999999999"})
    expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --max-memory " + bad, 1,
                  std::string("--max-memory '") + bad + "'");
  expectFailure("info '" + kSample + "' --max-memory 2Q", 1, "--max-memory '2Q'");
  expectFailure("view '" + kSample + "' --max-memory 2Q", 1, "--max-memory '2Q'");  // before any window opens
}

// A picture whose buffers exceed the budget is refused before rendering, as is a --size
// beyond 16384 per side.
TEST_F(Cli, HugeImagesAreRefusedWithAMessage) {
  const std::string out = "' -o '" + (dir_ / "out.png").string() + "'";
  expectFailure("render '" + kSample + out + " --size 100000x100000", 1, "--size '100000x100000'");
  expectFailure("render '" + kSample + out + " --size 4096x4096 --max-memory 256M", 1, "image 4096 x 4096");
  CommandResult r = voxray("render '" + kSample + out + " --size 4096x4096 --max-memory 256M");
  EXPECT_NE(r.err.find("memory budget of 256.0 MiB"), std::string::npos) << r.err;
  // Checked before the volume is read: a volume header over the budget too is not reached.
  std::string big = write("big.nrrd", "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 2048 1024 1024\nencoding: raw\n\n");
  expectFailure("render '" + big + out + " --size 4096x4096 --max-memory 256M", 1, "image 4096 x 4096");
}

// A tiny step on a thin box: one warning line, and the render still finishes.
TEST_F(Cli, TinyStepWarnsOnceAndFinishes) {
  std::string raw = write("thin.raw", std::string(4 * 4 * 4, '\x40'));
  std::string scene = write("thin.json", R"({"volume": {"path": "thin.raw", "raw": {"dims": [4, 4, 4], "type": "uint8",
      "spacing": [1, 1, 0.001]}}, "render": {"step": 0.001}})");
  const fs::path png = dir_ / "thin.png";
  CommandResult r = voxray("render '" + scene + "' -o '" + png.string() + "' --size 2x2 --turntable 2");
  EXPECT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(r.err.rfind("voxray: warning: render.step 0.001 would take up to ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 2) << r.err;  // the warning and the turntable line
  EXPECT_TRUE(fs::exists(dir_ / "thin_0001.png"));
}

// A render killed half way leaves no output file: the picture is written to a temporary
// name and renamed only when it is complete.
TEST_F(Cli, KilledRenderLeavesNoOutputFile) {
  const fs::path png = dir_ / "killed.png";
  std::string cmd = "{ '";  // appended: GCC 12 warns falsely (-Wrestrict) on "'" + string + ...
  cmd += VOXRAY_EXE;
  cmd += "' render '" + kSample + "' -o '" + png.string() +
         "' --size 2048x2048 --set render.step=0.05 --set render.frames=8 --threads 1 "
         "& pid=$!; sleep 1; kill -9 $pid; wait $pid; } 2>/dev/null; exit 0";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  EXPECT_FALSE(fs::exists(png));
  for (const auto& e : fs::directory_iterator(dir_))
    EXPECT_EQ(e.path().filename().string().find("killed.png"), std::string::npos) << e.path();
}

TEST_F(Cli, PresetsLeavesOutAFileThatIsNotAPresetAndSaysSo) {
  // $VOXRAY_PRESETS is searched first; a ParaView map there is no voxray preset.
  write("mine.json", R"({"description": "mine", "tf": {"type": "points"}})");
  std::string other = write("pvmap.json", R"([{"Name": "a", "RGBPoints": [0, 0, 0, 0]}, {"Name": "b", "RGBPoints": [1, 1, 1, 1]}])");
  CommandResult r = ::voxray::test::runVoxray("presets", dir_, "VOXRAY_PRESETS='" + dir_.string() + "' ");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_NE(r.out.find("mine "), std::string::npos) << r.out;
  EXPECT_NE(r.out.find("ct-bone "), std::string::npos) << r.out;
  EXPECT_EQ(r.out.find("pvmap"), std::string::npos) << r.out;
  EXPECT_EQ(r.err, "voxray: warning: " + other + ": not a voxray preset (an object with a 'tf' key); preset 'pvmap' left out\n");
}

TEST_F(Cli, HugeTfSpanIsOneErrorNotACrash) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "out.png").string() + "' --set tf.window=1e308 --set tf.level=0",
                1, "beyond what the renderers hold");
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

// ---------------------------------------------------------------- output formats and turntable

TEST_F(Cli, OutputFormatFollowsTheExtensionAndBitDepth) {
  fs::path png8 = dir_ / "a.png", png16 = dir_ / "b.png", exr = dir_ / "c.exr";
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + png8.string() + "' --size 20x16 --set render.jitter=false").exit_code, 0);
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + png16.string() + "' --size 20x16 --set render.jitter=false --bit-depth 16")
                .exit_code,
            0);
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + exr.string() + "' --size 20x16 --set render.jitter=false").exit_code, 0);
  const voxray::test::Rgba16Image deep = voxray::test::readPng16(png16);
  EXPECT_EQ(deep.width, 20);
  EXPECT_EQ(deep.height, 16);
  const voxray::Image linear = voxray::test::readExr(exr);
  ASSERT_EQ(linear.width, 20);
  ASSERT_EQ(linear.height, 16);
  // The same render in three files: the EXR quantised is the 16-bit and the 8-bit PNG.
  EXPECT_EQ(voxray::toRgba16(linear), deep.rgba);
  EXPECT_EQ(voxray::toRgba8(linear), voxray::readPng(png8).rgba);
}

TEST_F(Cli, BadOutputFormatIsAUsageError) {
  const fs::path out = dir_ / "out.png";
  voxray::test::expectCliFailure("render '" + kSample + "' -o '" + (dir_ / "out.jpg").string() + "'", dir_, 2, "'.jpg'",
                                 dir_ / "out.jpg");
  voxray::test::expectCliFailure("render '" + kSample + "' -o '" + (dir_ / "out.exr").string() + "' --bit-depth 16", dir_,
                                 2, "--bit-depth", dir_ / "out.exr");
  expectFailure("render '" + kSample + "' -o '" + out.string() + "' --bit-depth 12", 2, "--bit-depth");
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "turn_%s.png").string() + "' --turntable 3", 2, "%d");
  expectFailure("render '" + kSample + "' -o '" + out.string() + "' --turntable 0", 2, "--turntable");
}

namespace {
// The files of dir_ other than the captured stdout and stderr, sorted.
std::vector<std::string> outputFiles(const fs::path& dir) {
  std::vector<std::string> names;
  for (const auto& e : fs::directory_iterator(dir))
    if (e.path().filename() != "stdout.txt" && e.path().filename() != "stderr.txt") names.push_back(e.path().filename());
  std::sort(names.begin(), names.end());
  return names;
}
}  // namespace

TEST_F(Cli, TurntableWritesNumberedFramesAndFrameZeroIsThePlainRender) {
  const std::string common = " --size 24x20 --set render.jitter=false";
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + (dir_ / "plain.png").string() + "'" + common).exit_code, 0);
  const std::string plain = slurp(dir_ / "plain.png");
  fs::remove(dir_ / "plain.png");
  CommandResult r = voxray("render '" + kSample + "' -o '" + (dir_ / "turn_%03d.png").string() + "' --turntable 4" + common);
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(outputFiles(dir_), (std::vector<std::string>{"turn_000.png", "turn_001.png", "turn_002.png", "turn_003.png"}));
  // Not a terminal: no progress bar, one final line.
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find("4 frames"), std::string::npos) << r.err;
  EXPECT_EQ(r.err.find('\r'), std::string::npos) << r.err;
  EXPECT_EQ(slurp(dir_ / "turn_000.png"), plain);
  EXPECT_NE(slurp(dir_ / "turn_001.png"), plain);
  EXPECT_NE(slurp(dir_ / "turn_002.png"), slurp(dir_ / "turn_001.png"));
}

TEST_F(Cli, TurntableWithoutAPatternNumbersTheStem) {
  CommandResult r = voxray("render '" + kSample + "' -o '" + (dir_ / "spin.exr").string() +
                           "' --turntable 3 --size 12x10 --stats");
  ASSERT_EQ(r.exit_code, 0) << r.err;
  EXPECT_EQ(outputFiles(dir_), (std::vector<std::string>{"spin_0000.exr", "spin_0001.exr", "spin_0002.exr"}));
  EXPECT_EQ(std::count(r.out.begin(), r.out.end(), '\n'), 3) << r.out;  // one --stats line per frame
  EXPECT_EQ(voxray::test::readExr(dir_ / "spin_0002.exr").width, 12);
}

TEST_F(Cli, TurntableOnTheGlRendererMatchesTheCpu) {
  const std::string common = "' --turntable 2 --size 24x20 --set render.jitter=false";
  CommandResult gl = voxray("render '" + kSample + "' -o '" + (dir_ / "gl.png").string() + common + " --renderer gl");
  if (gl.exit_code != 0 && (gl.err.find("EGL") != std::string::npos || gl.err.find("OpenGL") != std::string::npos))
    GTEST_SKIP() << "no headless OpenGL: " << gl.err;
  ASSERT_EQ(gl.exit_code, 0) << gl.err;
  ASSERT_EQ(voxray("render '" + kSample + "' -o '" + (dir_ / "cpu.png").string() + common).exit_code, 0);
  for (const char* frame : {"_0000.png", "_0001.png"})
    EXPECT_GE(voxray::psnr(voxray::readPng(dir_ / ("gl" + std::string(frame))).rgba,
                           voxray::readPng(dir_ / ("cpu" + std::string(frame))).rgba),
              35.0)
        << frame;
}

TEST_F(Cli, FailedTurntableLeavesNoFrames) {
  expectFailure("render '" + kSample + "' -o '" + (dir_ / "turn_%d.png").string() + "' --turntable 3 --set render.mode=bogus",
                1, "render.mode");
  expectFailure("render '" + (dir_ / "absent.nrrd").string() + "' -o '" + (dir_ / "turn_%d.png").string() +
                    "' --turntable 3", 1, "absent.nrrd");
  EXPECT_EQ(outputFiles(dir_), std::vector<std::string>{});
}
