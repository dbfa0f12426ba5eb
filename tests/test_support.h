#pragma once
// Shared helpers for the tests: procedural volumes whose values are known in closed
// form, one call that renders a scene on the CPU, a fixture with a scratch folder, the
// check of a failing command, and readers of 16-bit PNG and EXR. The loader and CLI
// helpers (TempDir, expectLoadError, runVoxray) are in io_test_support.h.
#include <gtest/gtest.h>
#include <png.h>
#include <sys/wait.h>
#include <unistd.h>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfInputFile.h>

#include <algorithm>
#include <cmath>
#include <csetjmp>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include "core/image.h"
#include "core/render_params.h"
#include "core/scene.h"
#include "core/transfer_function.h"
#include "cpu/cpu_renderer.h"
#include "io_test_support.h"

namespace voxray::test {

// A float32 volume with value f(i, j, k) at each voxel centre.
inline Volume proceduralVolume(std::array<std::int64_t, 3> dims, const std::function<float(int, int, int)>& f,
                               glm::dvec3 spacing = glm::dvec3(1.0)) {
  Volume v = makeVolume(dims, ScalarType::f32, spacing);
  float* p = v.voxels<float>();
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i) *p++ = f(i, j, k);
  computeRange(v);
  v.source = "procedural";
  return v;
}

// An orthographic camera looking along `axis` (0 x, 1 y, 2 z) through the centre of
// the world box, showing exactly `view_height` world units vertically.
inline void lookAlongAxis(Scene& s, const Volume& v, int axis, double view_height) {
  auto b = v.worldBounds();
  glm::dvec3 c = 0.5 * (b[0] + b[1]);
  glm::dvec3 dir(0.0);
  dir[axis] = 1.0;
  s.camera.projection = Projection::orthographic;
  s.camera.target = c;
  s.camera.position = c - dir * (2.0 * glm::length(b[1] - b[0]) + 1.0);
  s.camera.up = axis == 2 ? glm::dvec3(0, 1, 0) : glm::dvec3(0, 0, 1);
  s.camera.ortho_height = view_height;
}

// Looking along +x at a volume with step 1: every sample falls on a voxel centre and each
// pixel sees one voxel row. TF: grey ramp over [0, 100], opaque.
inline Scene alongTheRows(const Volume& v, RenderMode mode) {
  Scene s;
  s.render.mode = mode;
  s.render.step = 1.0;
  s.render.jitter = false;
  s.tf.range = glm::dvec2(0.0, 100.0);
  s.tf.color_points = {{0.0, 0, 0, 0}, {100.0, 1, 1, 1}};
  s.tf.opacity_points = {{0.0, 1.0}, {100.0, 1.0}};
  s.image.width = int(v.dims[1]);
  s.image.height = int(v.dims[2]);
  lookAlongAxis(s, v, 0, double(v.dims[2]));
  return s;
}

// MIP (extreme 100) or MinIP (extreme 0) of 12 x 6 x 5 random values in [10, 90) with a
// wall of the extreme at x = kWall .. kWall + 2, seen along the rows without brick leaps:
// a ray can stop after kWall + 1 samples. Three voxels thick so that a texture unit's
// filter, whose weights are coarse (8 bits on llvmpipe), also reaches the extreme
// exactly, at the latest in the middle.
inline constexpr int kWall = 3;
struct WallCase {
  float extreme;
  Volume volume;
  Scene scene;
  RenderParams params;
  TransferTable table;
};
inline WallCase wallCase(RenderMode mode) {
  WallCase c;
  c.extreme = mode == RenderMode::mip ? 100.0f : 0.0f;
  std::mt19937 rng(4);
  std::uniform_real_distribution<float> u(10.0f, 90.0f);
  c.volume = proceduralVolume({12, 6, 5}, [&](int i, int, int) { return i >= kWall && i <= kWall + 2 ? c.extreme : u(rng); });
  c.scene = alongTheRows(c.volume, mode);
  c.params = makeRenderParams(c.scene, c.volume);
  c.params.mode.w = 0;  // no brick leaps: only the stop
  c.table = bakeTransferFunction(c.scene.tf, c.volume.range);
  return c;
}

inline Image render(const Volume& v, const Scene& s, int threads = 0, RenderStats* stats = nullptr) {
  TransferTable table = bakeTransferFunction(s.tf, v.range);
  return renderCpu(v, makeRenderParams(s, v), table, threads, stats);
}

// A fresh folder per test (named after the process and the test), removed afterwards.
class ScratchDirTest : public ::testing::Test {
 protected:
  explicit ScratchDirTest(std::string prefix) : prefix_(std::move(prefix)) {}
  void SetUp() override {
    dir_ = std::filesystem::temp_directory_path() /
           (prefix_ + std::to_string(::getpid()) + "_" + ::testing::UnitTest::GetInstance()->current_test_info()->name());
    std::filesystem::remove_all(dir_);
    std::filesystem::create_directories(dir_);
  }
  void TearDown() override { std::filesystem::remove_all(dir_); }

  std::string write(const std::string& name, const std::string& content) const {
    std::filesystem::path p = dir_ / name;
    std::ofstream(p, std::ios::binary) << content;
    return p.string();
  }
  std::filesystem::path dir_;

 private:
  std::string prefix_;
};

// A failing command: the expected exit code, exactly one "voxray: error:" line that
// mentions `needle`, and no output image `output` nor a temporary file of it in `dir`.
inline void expectCliFailure(const std::string& args, const std::filesystem::path& dir, int code,
                             const std::string& needle, const std::filesystem::path& output) {
  CommandResult r = runVoxray(args, dir);
  EXPECT_EQ(r.exit_code, code) << args << "\n" << r.err;
  EXPECT_EQ(r.err.rfind("voxray: error: ", 0), 0u) << r.err;
  EXPECT_EQ(std::count(r.err.begin(), r.err.end(), '\n'), 1) << r.err;
  EXPECT_NE(r.err.find(needle), std::string::npos) << "expected '" << needle << "' in: " << r.err;
  EXPECT_FALSE(std::filesystem::exists(output)) << args;
  std::string temporary = ".";  // appended: GCC 12 warns falsely (-Wrestrict) on "." + string + ...
  temporary += output.filename().string();
  temporary += ".tmp";
  for (const auto& e : std::filesystem::directory_iterator(dir))
    EXPECT_EQ(e.path().filename().string().find(temporary), std::string::npos) << "temporary file left behind";
}

// A 16-bit RGBA PNG read with libpng (stb reads 8 bits only): samples in host order, row 0
// at the top; empty for anything else. The classic API, because the simplified one turns
// 16-bit data into linear premultiplied light.
struct Rgba16Image {
  int width = 0, height = 0;
  std::vector<std::uint16_t> rgba;
};
// Only trivially destructible objects live across the setjmp, as longjmp requires.
inline bool readPng16Stream(std::FILE* f, Rgba16Image& image) {
  png_structp reader = png_create_read_struct(PNG_LIBPNG_VER_STRING, nullptr, nullptr, nullptr);
  png_infop info = png_create_info_struct(reader);
  if (setjmp(png_jmpbuf(reader))) {
    png_destroy_read_struct(&reader, &info, nullptr);
    return false;
  }
  png_init_io(reader, f);
  png_read_png(reader, info, PNG_TRANSFORM_IDENTITY, nullptr);
  const bool rgba16 = png_get_bit_depth(reader, info) == 16 && png_get_color_type(reader, info) == PNG_COLOR_TYPE_RGB_ALPHA;
  if (rgba16) {
    image.width = int(png_get_image_width(reader, info));
    image.height = int(png_get_image_height(reader, info));
    png_bytepp rows = png_get_rows(reader, info);
    image.rgba.resize(std::size_t(image.width) * std::size_t(image.height) * 4);
    for (int y = 0; y < image.height; ++y)
      for (int x = 0; x < image.width * 4; ++x)  // big-endian in the file
        image.rgba[std::size_t(y) * std::size_t(image.width) * 4 + std::size_t(x)] =
            std::uint16_t(rows[y][2 * x] << 8 | rows[y][2 * x + 1]);
  }
  png_destroy_read_struct(&reader, &info, nullptr);
  return rgba16;
}
inline Rgba16Image readPng16(const std::filesystem::path& path) {
  Rgba16Image image;
  std::FILE* f = std::fopen(path.c_str(), "rb");
  EXPECT_NE(f, nullptr) << "cannot open " << path;
  if (!f) return image;
  const bool ok = readPng16Stream(f, image);
  std::fclose(f);
  EXPECT_TRUE(ok) << path << " is not a readable 16-bit RGBA PNG";
  return image;
}

// The R, G, B, A float channels of an EXR, row 0 at the top.
inline Image readExr(const std::filesystem::path& path) {
  Imf::InputFile file(path.c_str());
  const Imath::Box2i window = file.header().dataWindow();
  Image image(window.max.x - window.min.x + 1, window.max.y - window.min.y + 1);
  Imf::FrameBuffer frame;
  char* base = reinterpret_cast<char*>(image.pixels.data()) -
               (std::ptrdiff_t(window.min.x) + std::ptrdiff_t(window.min.y) * image.width) * std::ptrdiff_t(sizeof(glm::vec4));
  const char* names[4] = {"R", "G", "B", "A"};
  for (int c = 0; c < 4; ++c) {
    EXPECT_NE(file.header().channels().findChannel(names[c]), nullptr) << path << " lacks channel " << names[c];
    EXPECT_EQ(file.header().channels().findChannel(names[c])->type, Imf::FLOAT) << names[c];
    frame.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float), sizeof(glm::vec4),
                                      sizeof(glm::vec4) * std::size_t(image.width)));
  }
  file.setFrameBuffer(frame);
  file.readPixels(window.min.y, window.max.y);
  return image;
}

// sceneFromJson(scene) must refuse it with a voxray::Error whose message holds each of
// `mentions` (the key and what is wrong with it).
inline void expectSceneRefused(const nlohmann::json& scene, std::initializer_list<std::string> mentions) {
  try {
    sceneFromJson(scene, "scene.json", ".");
    ADD_FAILURE() << "the scene was accepted";
  } catch (const Error& e) {
    for (const std::string& mention : mentions)
      EXPECT_NE(std::string(e.what()).find(mention), std::string::npos) << e.what();
  }
}

}  // namespace voxray::test
