// The viewer's Session without GL or a window: a bad file opened, or a bad value typed into
// a field, must be refused with a one-line message and leave the volume, scene and
// everything derived from them as they were (issue 6: "the viewer survives every bad file
// and every bad value typed into a field").
#include <gtest/gtest.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/scene.h"
#include "io/scene_file.h"
#include "io_test_support.h"
#include "viewer/session.h"

namespace fs = std::filesystem;
using namespace voxray;
using namespace voxray::viewer;
using voxray::test::TempDir;

namespace {

constexpr double kNaN = std::numeric_limits<double>::quiet_NaN();
constexpr double kInf = std::numeric_limits<double>::infinity();

void writeBytes(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out.write(bytes.data(), std::streamsize(bytes.size()));
}

// A legacy VTK file of n^3 unsigned bytes, voxel (i, j, k) = (i + 2j + 3k) * scale.
std::string vtkVolume(int n, int scale) {
  std::string text = "# vtk DataFile Version 2.0\nsession test\nBINARY\nDATASET STRUCTURED_POINTS\nDIMENSIONS " +
                     std::to_string(n) + " " + std::to_string(n) + " " + std::to_string(n) +
                     "\nORIGIN 0 0 0\nSPACING 1 1 1\nPOINT_DATA " + std::to_string(n * n * n) +
                     "\nSCALARS s unsigned_char 1\nLOOKUP_TABLE default\n";
  for (int k = 0; k < n; ++k)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) text.push_back(char((i + 2 * j + 3 * k) * scale));
  return text + "\n";
}

// Everything a Session exposes, copied, so that "unchanged" can be checked field by field.
struct Snapshot {
  nlohmann::json scene, resolved_tf, home_camera;
  fs::path input;
  std::array<std::int64_t, 3> dims{};
  std::vector<std::byte> voxels;
  const std::byte* voxel_address = nullptr;
  glm::dvec2 range{};
  std::vector<glm::vec4> table;
  float table_lo = 0, table_hi = 0;
  std::vector<double> histogram;
  std::vector<std::string> tf_warnings;
  std::vector<unsigned char> params;
  std::uint64_t revision = 0, volume_revision = 0;

  explicit Snapshot(const Session& s) {
    scene = sceneToJson(s.scene(), {});
    Scene tf_only, camera_only;
    tf_only.tf = s.resolvedTf();
    resolved_tf = sceneToJson(tf_only, {})["tf"];
    camera_only.camera = s.homeCamera();
    home_camera = sceneToJson(camera_only, {})["camera"];
    input = s.input();
    dims = s.volume().dims;
    const std::byte* bytes = s.volume().data.data();
    voxels.assign(bytes, bytes + s.volume().byteCount());
    voxel_address = bytes;
    range = s.volume().range;
    table = s.table().rgba;
    table_lo = s.table().lo;
    table_hi = s.table().hi;
    histogram = s.histogram().counts;
    tf_warnings = s.tfWarnings();
    const RenderParams& p = s.params();
    params.assign(reinterpret_cast<const unsigned char*>(&p), reinterpret_cast<const unsigned char*>(&p) + sizeof p);
    revision = s.revision();
    volume_revision = s.volumeRevision();
  }
};

void expectUnchanged(const Snapshot& before, const Session& s, const std::string& what) {
  const Snapshot now(s);
  EXPECT_EQ(now.scene, before.scene) << what;
  EXPECT_EQ(now.resolved_tf, before.resolved_tf) << what;
  EXPECT_EQ(now.home_camera, before.home_camera) << what;
  EXPECT_EQ(now.input, before.input) << what;
  EXPECT_EQ(now.dims, before.dims) << what;
  EXPECT_EQ(now.voxel_address, before.voxel_address) << what << ": the volume was replaced";
  EXPECT_TRUE(now.voxels == before.voxels) << what << ": the voxels changed";
  EXPECT_EQ(now.range, before.range) << what;
  EXPECT_TRUE(now.table == before.table) << what << ": the baked TF changed";
  EXPECT_EQ(now.table_lo, before.table_lo) << what;
  EXPECT_EQ(now.table_hi, before.table_hi) << what;
  EXPECT_EQ(now.histogram, before.histogram) << what;
  EXPECT_EQ(now.tf_warnings, before.tf_warnings) << what;
  EXPECT_TRUE(now.params == before.params) << what << ": the render parameters changed";
  EXPECT_EQ(now.revision, before.revision) << what;
  EXPECT_EQ(now.volume_revision, before.volume_revision) << what;
}

class SessionTest : public ::testing::Test {
 protected:
  void SetUp() override {
    good_ = dir_ / "good.vtk";
    writeBytes(good_, vtkVolume(8, 5));
    session_.adopt(loadInput(good_, 64, 48));
    ASSERT_TRUE(session_.hasVolume());
  }

  // Opens `path` as the viewer does (loadInput, then adopt only when it loaded): it must
  // throw a one-line voxray::Error naming `names` (when given), and the session must stay.
  void expectOpenRefused(const fs::path& path, const std::string& names) {
    const Snapshot before(session_);
    std::string message;
    try {
      session_.adopt(loadInput(path, 64, 48));
      ADD_FAILURE() << path << " opened";
    } catch (const Error& e) {
      message = e.what();
    } catch (const std::exception& e) {
      ADD_FAILURE() << path << ": not a voxray::Error: " << e.what();
    }
    EXPECT_FALSE(message.empty()) << path;
    EXPECT_EQ(message.find('\n'), std::string::npos) << "more than one line: " << message;
    if (!names.empty()) {
      EXPECT_NE(message.find(names), std::string::npos) << "does not name " << names << ": " << message;
    }
    expectUnchanged(before, session_, "opening " + path.string());
  }

  // Applies `change` to a copy of the scene: applyEdit must refuse it with a message
  // (mentioning `mentions`) and leave the session as it was.
  void expectEditRefused(const std::string& what, const std::function<void(Scene&)>& change,
                         const std::string& mentions = "") {
    const Snapshot before(session_);
    Scene edit = session_.scene();
    change(edit);
    std::string error;
    bool applied = false;
    try {
      applied = session_.applyEdit(edit, error);
    } catch (const std::exception& e) {
      ADD_FAILURE() << what << ": applyEdit threw instead of refusing: " << e.what();
    }
    EXPECT_FALSE(applied) << what << " was accepted";
    EXPECT_FALSE(error.empty()) << what << ": refused without a message";
    EXPECT_EQ(error.find('\n'), std::string::npos) << what << ": " << error;
    if (!mentions.empty()) {
      EXPECT_NE(error.find(mentions), std::string::npos) << what << ": " << error;
    }
    expectUnchanged(before, session_, what);
  }

  TempDir dir_;
  fs::path good_;
  Session session_;
};

TEST_F(SessionTest, AGoodEditIsAppliedSoTheChecksCanFail) {
  // The control case: the same machinery accepts a valid change and moves the revision.
  const std::uint64_t revision = session_.revision();
  Scene edit = session_.scene();
  edit.render.step = 0.25;
  edit.tf.window = 40.0;
  edit.tf.level = 30.0;
  std::string error;
  ASSERT_TRUE(session_.applyEdit(edit, error)) << error;
  EXPECT_TRUE(error.empty());
  EXPECT_EQ(session_.revision(), revision + 1);
  EXPECT_EQ(session_.scene().render.step, 0.25);
  // Unchanged scene: nothing to apply, no message.
  EXPECT_FALSE(session_.applyEdit(session_.scene(), error));
  EXPECT_TRUE(error.empty()) << error;
  // A second good file replaces the volume.
  writeBytes(dir_ / "other.vtk", vtkVolume(6, 7));
  session_.adopt(loadInput(dir_ / "other.vtk", 64, 48));
  EXPECT_EQ(session_.volume().dims[0], 6);
  EXPECT_EQ(session_.volumeRevision(), 2u);
}

TEST_F(SessionTest, OpeningABadFileKeepsThePreviousVolumeAndScene) {
  // Missing files, volume and scene.
  expectOpenRefused(dir_ / "missing.vtk", (dir_ / "missing.vtk").string());
  expectOpenRefused(dir_ / "missing.json", (dir_ / "missing.json").string());
  // Truncated: the header promises 512 voxels, the file holds 100 of them.
  const std::string whole = vtkVolume(8, 5);
  writeBytes(dir_ / "truncated.vtk", whole.substr(0, whole.size() - 413));
  expectOpenRefused(dir_ / "truncated.vtk", (dir_ / "truncated.vtk").string());
  writeBytes(dir_ / "header-only.vtk", whole.substr(0, 40));
  expectOpenRefused(dir_ / "header-only.vtk", (dir_ / "header-only.vtk").string());
  writeBytes(dir_ / "empty.nii", "");
  expectOpenRefused(dir_ / "empty.nii", (dir_ / "empty.nii").string());
  // Wrong type: a scene file where a NIfTI belongs, a PNG named .tif, text named .dcm,
  // a JSON file that is not a scene, a folder that is no dataset.
  writeBytes(dir_ / "scene.nii", R"({"volume": {"path": "good.vtk"}})");
  expectOpenRefused(dir_ / "scene.nii", (dir_ / "scene.nii").string());
  fs::copy_file(fs::path(VOXRAY_SOURCE_DIR) / "examples" / "ct-lut.png", dir_ / "picture.tif");
  expectOpenRefused(dir_ / "picture.tif", (dir_ / "picture.tif").string());
  writeBytes(dir_ / "notes.dcm", "these are not DICOM bytes\n");
  expectOpenRefused(dir_ / "notes.dcm", (dir_ / "notes.dcm").string());
  writeBytes(dir_ / "list.json", "[1, 2, 3]");
  expectOpenRefused(dir_ / "list.json", (dir_ / "list.json").string());
  writeBytes(dir_ / "broken.json", R"({"volume": {"path": "good.vtk"})");
  expectOpenRefused(dir_ / "broken.json", (dir_ / "broken.json").string());
  fs::create_directories(dir_ / "empty-folder");
  expectOpenRefused(dir_ / "empty-folder", (dir_ / "empty-folder").string());
  // A scene that parses but names a missing or truncated volume: the message names the volume.
  writeBytes(dir_ / "names-missing.json", R"({"volume": {"path": "gone.vtk"}})");
  expectOpenRefused(dir_ / "names-missing.json", (dir_ / "gone.vtk").string());
  writeBytes(dir_ / "names-truncated.json", R"({"volume": {"path": "truncated.vtk"}})");
  expectOpenRefused(dir_ / "names-truncated.json", (dir_ / "truncated.vtk").string());
  // A good volume with a bad scene around it: a bad value, an unknown preset, a TF file
  // that does not parse, a camera the marcher cannot use.
  writeBytes(dir_ / "bad-step.json", R"({"volume": {"path": "good.vtk"}, "render": {"step": -1}})");
  expectOpenRefused(dir_ / "bad-step.json", (dir_ / "bad-step.json").string());
  writeBytes(dir_ / "bad-preset.json", R"({"volume": {"path": "good.vtk"}, "tf": {"type": "preset", "preset": "nope"}})");
  expectOpenRefused(dir_ / "bad-preset.json", "nope");
  writeBytes(dir_ / "garbage.xml", "<ColorMaps><ColorMap");
  writeBytes(dir_ / "bad-tf.json", R"({"volume": {"path": "good.vtk"}, "tf": {"type": "file", "file": "garbage.xml"}})");
  expectOpenRefused(dir_ / "bad-tf.json", (dir_ / "garbage.xml").string());
  writeBytes(dir_ / "bad-camera.json",
             R"({"volume": {"path": "good.vtk"}, "camera": {"position": [1, 2, 3], "target": [1, 2, 3]}})");
  expectOpenRefused(dir_ / "bad-camera.json", "camera.target");
}

TEST_F(SessionTest, EveryBadFieldValueIsRefusedAndChangesNothing) {
  for (double bad : {kNaN, kInf, -kInf, -0.5, 0.0, 1e-9, 101.0})
    expectEditRefused("render.step " + std::to_string(bad), [&](Scene& s) { s.render.step = bad; }, "render.step");
  for (double bad : {kNaN, kInf, -0.1, 1.5})
    expectEditRefused("render.early_exit " + std::to_string(bad), [&](Scene& s) { s.render.early_exit = bad; },
                      "render.early_exit");
  for (int bad : {0, -1, 4097})
    expectEditRefused("render.frames " + std::to_string(bad), [&](Scene& s) { s.render.frames = bad; }, "render.frames");
  for (double bad : {kNaN, kInf})
    expectEditRefused("render.iso_value", [&](Scene& s) { s.render.iso_value = bad; }, "render.iso_value");

  for (int bad : {0, -1, 16385, std::numeric_limits<int>::max(), std::numeric_limits<int>::min()}) {
    expectEditRefused("image.width " + std::to_string(bad), [&](Scene& s) { s.image.width = bad; }, "image.width");
    expectEditRefused("image.height " + std::to_string(bad), [&](Scene& s) { s.image.height = bad; }, "image.height");
  }
  for (double bad : {kNaN, -0.1, 1.1})
    expectEditRefused("image.background", [&](Scene& s) { s.image.background.g = bad; }, "image.background");

  for (double bad : {kNaN, kInf, 0.0, -30.0, 179.5, 1e9})
    expectEditRefused("camera.fov_deg " + std::to_string(bad), [&](Scene& s) { s.camera.fov_deg = bad; }, "camera.fov_deg");
  for (double bad : {kNaN, kInf, 0.0, -1.0})
    expectEditRefused("camera.ortho_height", [&](Scene& s) { s.camera.ortho_height = bad; }, "camera.ortho_height");
  for (double bad : {kNaN, kInf, -kInf}) {
    expectEditRefused("camera.position", [&](Scene& s) { s.camera.position = glm::dvec3(bad, 0, 0); }, "camera.position");
    expectEditRefused("camera.target", [&](Scene& s) { s.camera.target = glm::dvec3(0, bad, 0); }, "camera.target");
    expectEditRefused("camera.up", [&](Scene& s) { s.camera.up = glm::dvec3(0, 0, bad); }, "camera.up");
  }
  expectEditRefused("camera.up zero", [](Scene& s) { s.camera.up = glm::dvec3(0.0); }, "camera.up");
  expectEditRefused("camera at its target", [](Scene& s) {
    s.camera.position = glm::dvec3(4, 4, 4);
    s.camera.target = glm::dvec3(4, 4, 4);
  }, "camera.target");
  expectEditRefused("camera.up along the view", [](Scene& s) {
    s.camera.position = glm::dvec3(4, 4, 40);
    s.camera.target = glm::dvec3(4, 4, 4);
    s.camera.up = glm::dvec3(0, 0, 1);
  }, "camera.up");

  for (double bad : {kNaN, -1.0, 10.5}) {
    expectEditRefused("shading.ambient", [&](Scene& s) { s.shading.ambient = bad; }, "shading.ambient");
    expectEditRefused("shading.diffuse", [&](Scene& s) { s.shading.diffuse = bad; }, "shading.diffuse");
    expectEditRefused("shading.specular", [&](Scene& s) { s.shading.specular = bad; }, "shading.specular");
  }
  for (double bad : {kNaN, -1.0, 1e5})
    expectEditRefused("shading.shininess", [&](Scene& s) { s.shading.shininess = bad; }, "shading.shininess");
  for (double bad : {kNaN, 0.0, 17.0})
    expectEditRefused("shading.gradient_h", [&](Scene& s) { s.shading.gradient_h = bad; }, "shading.gradient_h");
  expectEditRefused("shading.threshold", [](Scene& s) { s.shading.threshold = kNaN; }, "shading.threshold");

  for (double bad : {kNaN, kInf, -1.0, 1001.0})
    expectEditRefused("light.intensity", [&](Scene& s) { s.light.intensity = bad; }, "light.intensity");
  expectEditRefused("light.color", [](Scene& s) { s.light.color = glm::dvec3(kNaN); }, "light.color");
  expectEditRefused("light.position", [](Scene& s) { s.light.position = glm::dvec3(kInf); }, "light.position");
  expectEditRefused("light without headlight or position", [](Scene& s) {
    s.light.headlight = false;
    s.light.position.reset();
  }, "light.position");

  expectEditRefused("65 clip planes",
                    [](Scene& s) { s.clip.planes.assign(kMaxClipPlanes + 1, glm::dvec4(1, 0, 0, -1)); }, "clip.planes");
  expectEditRefused("clip plane with a zero normal", [](Scene& s) { s.clip.planes = {glm::dvec4(0, 0, 0, 1)}; },
                    "clip.planes");
  expectEditRefused("clip plane with NaN", [](Scene& s) { s.clip.planes = {glm::dvec4(1, 0, kNaN, 1)}; }, "clip.planes");

  // The volume is changed by opening a file, never by an edit of the scene.
  expectEditRefused("volume.path", [&](Scene& s) { s.volume.path = dir_ / "other.vtk"; }, "volume");
  expectEditRefused("volume.series", [](Scene& s) { s.volume.series = "1.2.3"; }, "volume");
}

TEST_F(SessionTest, EveryBadTransferFunctionIsRefusedAndChangesNothing) {
  for (double bad : {kNaN, kInf, 0.0, -5.0})
    expectEditRefused("tf.window " + std::to_string(bad), [&](Scene& s) {
      s.tf.window = bad;
      s.tf.level = 50.0;
    }, "tf.window");
  for (double bad : {kNaN, kInf})
    expectEditRefused("tf.level", [&](Scene& s) {
      s.tf.window = 10.0;
      s.tf.level = bad;
    }, "tf.level");
  expectEditRefused("tf.window without tf.level", [](Scene& s) { s.tf.window = 10.0; }, "tf.level");
  expectEditRefused("tf.range empty", [](Scene& s) { s.tf.range = glm::dvec2(5.0, 5.0); }, "tf.range");
  expectEditRefused("tf.range reversed", [](Scene& s) { s.tf.range = glm::dvec2(9.0, 1.0); }, "tf.range");
  expectEditRefused("tf.range NaN", [](Scene& s) { s.tf.range = glm::dvec2(kNaN, 1.0); }, "tf.range");
  expectEditRefused("tf.range Inf", [](Scene& s) { s.tf.range = glm::dvec2(0.0, kInf); }, "tf.range");
  for (double bad : {kNaN, 0.0, -1.0})
    expectEditRefused("tf.unit_distance", [&](Scene& s) { s.tf.unit_distance = bad; }, "tf.unit_distance");
  expectEditRefused("colour point value NaN", [](Scene& s) { s.tf.color_points = {{kNaN, 1, 0, 0}}; }, "tf.color_points");
  expectEditRefused("colour point red 2", [](Scene& s) { s.tf.color_points = {{10, 2, 0, 0}}; }, "tf.color_points");
  expectEditRefused("opacity point alpha -1", [](Scene& s) { s.tf.opacity_points = {{10, -1}}; }, "tf.opacity_points");
  expectEditRefused("opacity point value Inf", [](Scene& s) { s.tf.opacity_points = {{kInf, 0.5}}; },
                    "tf.opacity_points");

  auto bands = [](std::vector<double> thresholds, std::size_t colors) {
    return [thresholds, colors](Scene& s) {
      s.tf.type = TfType::bands;
      s.tf.bands.thresholds = thresholds;
      s.tf.bands.colors.assign(colors, glm::dvec4(0.5));
    };
  };
  expectEditRefused("bands without colours", bands({}, 0), "tf.bands");
  expectEditRefused("bands with a colour too few", bands({10, 20}, 2), "tf.bands.colors");
  expectEditRefused("bands not increasing", bands({20, 10}, 3), "tf.bands.thresholds");
  expectEditRefused("band threshold NaN", bands({kNaN}, 2), "tf.bands.thresholds");
  expectEditRefused("band thresholds infinite", bands({-kInf, kInf}, 3), "tf.bands.thresholds");
  expectEditRefused("band colour 1.5", [](Scene& s) {
    s.tf.type = TfType::bands;
    s.tf.bands.thresholds = {10};
    s.tf.bands.colors = {glm::dvec4(0.5), glm::dvec4(1.5)};
  }, "tf.bands.colors");

  expectEditRefused("unknown preset", [](Scene& s) {
    s.tf.type = TfType::preset;
    s.tf.preset = "no-such-preset";
  }, "no-such-preset");
  expectEditRefused("empty preset", [](Scene& s) { s.tf.type = TfType::preset; }, "tf.preset");

  writeBytes(dir_ / "garbage.json", "{ not json");
  writeBytes(dir_ / "garbage.xml", "<ColorMaps><ColorMap name=");
  writeBytes(dir_ / "garbage.1dt", "three\nlines of\nwords\n");
  writeBytes(dir_ / "empty.1dt", "");
  for (const char* name : {"garbage.json", "garbage.xml", "garbage.1dt", "empty.1dt", "missing.xml"})
    expectEditRefused(std::string("tf file ") + name, [&](Scene& s) {
      s.tf.type = TfType::file;
      s.tf.file = dir_ / name;
    }, name);
  expectEditRefused("tf file without a path", [](Scene& s) { s.tf.type = TfType::file; }, "tf.file");
  fs::copy_file(fs::path(VOXRAY_SOURCE_DIR) / "examples" / "ct-lut.png", dir_ / "lut-as-tf.json");
  expectEditRefused("a PNG as a TF file", [&](Scene& s) {
    s.tf.type = TfType::file;
    s.tf.file = dir_ / "lut-as-tf.json";
  }, "lut-as-tf.json");

  writeBytes(dir_ / "not-a.png", "plain text, not PNG");
  for (const char* name : {"not-a.png", "missing.png"})
    expectEditRefused(std::string("LUT ") + name, [&](Scene& s) {
      s.tf.type = TfType::lut;
      s.tf.lut = dir_ / name;
    }, name);
  expectEditRefused("LUT without a path", [](Scene& s) { s.tf.type = TfType::lut; }, "tf.lut");
}

TEST_F(SessionTest, ARefusedEditLeavesTheLastGoodEditInPlace) {
  // Good edit, bad edit, good edit: the bad one in the middle changes nothing, and the
  // session goes on accepting edits afterwards.
  Scene edit = session_.scene();
  edit.tf.type = TfType::preset;
  edit.tf.preset = "ct-bone";
  std::string error;
  ASSERT_TRUE(session_.applyEdit(edit, error)) << error;
  const Snapshot good(session_);
  Scene bad = session_.scene();
  bad.tf.preset = "ct-bone-typo";
  EXPECT_FALSE(session_.applyEdit(bad, error));
  EXPECT_NE(error.find("ct-bone-typo"), std::string::npos) << error;
  expectUnchanged(good, session_, "the typo");
  error.clear();
  Scene next = session_.scene();
  next.render.mode = RenderMode::mip;
  EXPECT_TRUE(session_.applyEdit(next, error)) << error;
  EXPECT_EQ(session_.scene().tf.preset, "ct-bone");
}

}  // namespace
