// The viewer's scripted mode (`voxray view INPUT --screenshot OUT --quit-after-frames N`)
// run as a process under Xvfb, against the headless `voxray render` (GL and CPU).
#include <gtest/gtest.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/image.h"
#include "io/png_io.h"

namespace fs = std::filesystem;
using nlohmann::json;
using namespace voxray;

namespace {

bool onPath(const std::string& tool) { return std::system(("command -v " + tool + " >/dev/null 2>&1").c_str()) == 0; }

// Appends rather than `"'" + s + "'"`, which trips a GCC 12 -Wrestrict false positive.
std::string quoted(const fs::path& p) {
  std::string q(1, '\'');
  q.append(p.string());
  q.push_back('\'');
  return q;
}

struct ProcessResult {
  int exit_code = -1;
  std::vector<std::string> stderr_lines;
};

// Runs a shell command with its stderr captured to a file.
ProcessResult run(const std::string& command, const fs::path& stderr_file) {
  ProcessResult r;
  int status = std::system((command + " >/dev/null 2>" + quoted(stderr_file)).c_str());
  r.exit_code = WIFEXITED(status) ? WEXITSTATUS(status) : -1;
  std::ifstream in(stderr_file);
  for (std::string line; std::getline(in, line);) r.stderr_lines.push_back(line);
  return r;
}

std::string joined(const std::vector<std::string>& lines) {
  std::string s;
  for (const auto& l : lines) s += l + "\n";
  return s;
}

class Viewer : public ::testing::Test {
 protected:
  void SetUp() override {
    const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
    dir_ = fs::temp_directory_path() / ("voxray-viewer-" + std::string(info->name()) + "-" + std::to_string(getpid()));
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }

  // examples/lab2-isosurface.json at 160 x 120 with 4 progressive frames, written to the
  // temp folder (with an absolute volume path, so it renders from there).
  fs::path smallScene() {
    std::ifstream in(fs::path(VOXRAY_SOURCE_DIR) / "examples" / "lab2-isosurface.json");
    json scene = json::parse(in);
    scene["volume"]["path"] = (fs::path(VOXRAY_SOURCE_DIR) / "data" / "lidc2-chest-ct.nrrd").string();
    scene["image"]["width"] = 160;
    scene["image"]["height"] = 120;
    scene["render"]["frames"] = 4;
    fs::path path = dir_ / "scene.json";
    std::ofstream(path) << scene.dump(2);
    return path;
  }
  static std::string xvfb() { return "xvfb-run -a -s '-screen 0 1280x1024x24' "; }
  static std::string exe() { return quoted(VOXRAY_EXE); }

  void expectSimilar(const fs::path& a, const fs::path& b) {
    Rgba8Image ia = readPng(a), ib = readPng(b);
    ASSERT_EQ(ia.width, ib.width);
    ASSERT_EQ(ia.height, ib.height);
    EXPECT_GE(psnr(ia.rgba, ib.rgba), 35.0) << a << " vs " << b;
  }
  static void expectOneErrorLine(const ProcessResult& r) {
    ASSERT_EQ(r.stderr_lines.size(), 1u) << joined(r.stderr_lines);
    EXPECT_EQ(r.stderr_lines[0].rfind("voxray: error: ", 0), 0u) << r.stderr_lines[0];
  }

  fs::path dir_;
};

#define REQUIRE_XVFB() \
  if (!onPath("xvfb-run")) GTEST_SKIP() << "xvfb-run is not on PATH: the viewer needs an X display to run"

// With either renderer the viewer's scripted screenshot is the headless render of the same
// renderer: the same frames summed in the same order (bit for bit on the CPU).
TEST_F(Viewer, ScreenshotMatchesTheHeadlessRenderOfEachRenderer) {
  REQUIRE_XVFB();
  fs::path scene = smallScene();
  for (std::string renderer : {"gl", "cpu"}) {
    SCOPED_TRACE(renderer);
    fs::path a = dir_ / ("view-" + renderer + ".png"), b = dir_ / ("render-" + renderer + ".png");
    ProcessResult view = run(xvfb() + exe() + " view " + quoted(scene) + " --renderer " + renderer + " --screenshot " +
                                 quoted(a) + " --quit-after-frames 4",
                             dir_ / "view.err");
    ASSERT_EQ(view.exit_code, 0) << joined(view.stderr_lines);
    ProcessResult render =
        run(exe() + " render " + quoted(scene) + " -o " + quoted(b) + " --renderer " + renderer, dir_ / "render.err");
    ASSERT_EQ(render.exit_code, 0) << joined(render.stderr_lines);
    Rgba8Image image = readPng(a);
    EXPECT_EQ(image.width, 160);
    EXPECT_EQ(image.height, 120);
    expectSimilar(a, b);
    if (renderer == "cpu") {
      EXPECT_EQ(image.rgba, readPng(b).rgba) << "the CPU path should be exact";
    }
  }
}

TEST_F(Viewer, SavedSceneRendersTheSameThroughTheCli) {
  REQUIRE_XVFB();
  fs::path scene = smallScene(), a = dir_ / "A.png", c = dir_ / "C.png", saved = dir_ / "saved.json";
  ProcessResult view = run("VOXRAY_VIEWER_SAVE_SCENE=" + quoted(saved) + " " + xvfb() + exe() + " view " + quoted(scene) +
                     " --screenshot " + quoted(a) + " --quit-after-frames 4",
                 dir_ / "view.err");
  ASSERT_EQ(view.exit_code, 0) << joined(view.stderr_lines);
  ASSERT_TRUE(fs::exists(saved));
  std::ifstream in(saved);
  json j = json::parse(in);
  EXPECT_EQ(j["image"]["width"], 160);
  EXPECT_EQ(j["image"]["height"], 120);
  EXPECT_EQ(j["render"]["frames"], 4);
  ProcessResult render = run(exe() + " render " + quoted(saved) + " -o " + quoted(c) + " --renderer gl", dir_ / "render.err");
  ASSERT_EQ(render.exit_code, 0) << joined(render.stderr_lines);
  expectSimilar(a, c);
}

// A TF from a ParaView file under a window/level: the viewer prints the file's warning like
// `voxray render` does, and shows the same picture (bit for bit on the CPU).
TEST_F(Viewer, TfFileUnderWindowLevelWarnsAndMatchesTheCli) {
  REQUIRE_XVFB();
  std::ofstream(dir_ / "tf.json") << R"([{"Name": "ramp", "NanColor": [1, 0, 0],
    "RGBPoints": [0, 0, 0, 0, 1, 1, 0.8, 0.6], "Points": [0, 0, 0.5, 0, 1, 0.5, 0.5, 0]}])";
  fs::path scene = smallScene(), a = dir_ / "view.png", b = dir_ / "render.png";
  json j;
  {
    std::ifstream in(scene);
    j = json::parse(in);
  }
  j["render"]["mode"] = "composite";
  j["tf"] = {{"type", "file"}, {"file", "tf.json"}, {"window", 120}, {"level", 140}};
  std::ofstream(scene) << j.dump(2);
  ProcessResult view = run(xvfb() + exe() + " view " + quoted(scene) + " --renderer cpu --screenshot " + quoted(a) +
                               " --quit-after-frames 4",
                           dir_ / "view.err");
  ASSERT_EQ(view.exit_code, 0) << joined(view.stderr_lines);
  EXPECT_NE(joined(view.stderr_lines).find("voxray: warning: " + (dir_ / "tf.json").string() + ": NanColor is not used"),
            std::string::npos)
      << joined(view.stderr_lines);
  ProcessResult render = run(exe() + " render " + quoted(scene) + " -o " + quoted(b) + " --renderer cpu", dir_ / "render.err");
  ASSERT_EQ(render.exit_code, 0) << joined(render.stderr_lines);
  EXPECT_EQ(readPng(a).rgba, readPng(b).rgba);
}

TEST_F(Viewer, BadInputExitsWithOneErrorLine) {
  REQUIRE_XVFB();
  fs::path broken = dir_ / "broken.nrrd", out = dir_ / "X.png";
  std::ofstream(broken) << "this is not a volume\n";
  ProcessResult view = run(xvfb() + exe() + " view " + quoted(broken) + " --screenshot " + quoted(out) + " --quit-after-frames 2",
                 dir_ / "view.err");
  EXPECT_EQ(view.exit_code, 1);
  expectOneErrorLine(view);
  EXPECT_NE(joined(view.stderr_lines).find("broken.nrrd"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
}

TEST_F(Viewer, WithoutADisplayExitsWithOneErrorLine) {
  fs::path scene = smallScene(), out = dir_ / "X.png";
  ProcessResult view = run("env -u DISPLAY -u WAYLAND_DISPLAY " + exe() + " view " + quoted(scene) + " --screenshot " +
                     quoted(out) + " --quit-after-frames 1",
                 dir_ / "view.err");
  EXPECT_EQ(view.exit_code, 1);
  expectOneErrorLine(view);
  EXPECT_NE(joined(view.stderr_lines).find("display"), std::string::npos);
  EXPECT_FALSE(fs::exists(out));
}

}  // namespace
