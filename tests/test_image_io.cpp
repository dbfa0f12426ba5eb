// Tests of the output images (src/io/image_io) and of the turntable orbit (core):
// 16-bit PNG and EXR round trips, the format chosen by extension, and the orbit's
// closed-form geometry and pictures.
#include <gtest/gtest.h>

#include <cmath>
#include <csignal>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <filesystem>
#include <random>

#include <glm/gtc/constants.hpp>

#include "core/image.h"
#include "core/render_params.h"
#include "io/image_io.h"
#include "io/png_io.h"
#include "io/scene_file.h"
#include "test_support.h"

namespace fs = std::filesystem;
using namespace voxray;
using test::TempDir;

namespace {

// Premultiplied pixels as a render leaves them, with the edge cases of the straight-alpha
// conversion: transparent, half transparent, over-bright (clamped), exact 0 and 1.
Image testImage() {
  Image image(37, 23);
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> u(0.0f, 1.0f);
  const float alphas[] = {1.0f, 0.5f, 0.25f, 0.0f, 0.9f};
  for (std::size_t n = 0; n < image.pixels.size(); ++n) {
    const float a = n % 7 == 6 ? u(rng) : alphas[n % 5];
    image.pixels[n] = glm::vec4(u(rng) * a, u(rng) * a, u(rng) * a, a);
  }
  image.pixels[0] = glm::vec4(1.5f, 0.0f, 1.0f, 1.0f);
  return image;
}

}  // namespace

TEST(ImageIo, Png16RoundTripIsTheImageQuantisedTo16BitsAndReducesToThe8BitPng) {
  TempDir dir;
  const Image image = testImage();
  writeImageAtomic(dir / "deep.png", image, ImageFormat::png16);
  writeImageAtomic(dir / "flat.png", image, ImageFormat::png8);
  const test::Rgba16Image deep = test::readPng16(dir / "deep.png");
  ASSERT_EQ(deep.width, image.width);
  ASSERT_EQ(deep.height, image.height);
  EXPECT_EQ(deep.rgba, toRgba16(image));

  // Reduced to 8 bits (v / 257, rounded), the 16-bit file is the 8-bit one; the two
  // roundings of the same float may differ by one only next to a half step.
  const Rgba8Image flat = readPng(dir / "flat.png");
  ASSERT_EQ(flat.rgba.size(), deep.rgba.size());
  int ties = 0;
  for (std::size_t n = 0; n < flat.rgba.size(); ++n) {
    const long reduced = std::lround(deep.rgba[n] / 257.0);
    if (reduced == flat.rgba[n]) continue;
    const double eighth = deep.rgba[n] / 257.0;
    EXPECT_LT(std::abs(eighth - std::floor(eighth) - 0.5), 0.5 / 257 + 1e-9) << "sample " << n;
    EXPECT_EQ(std::abs(reduced - long(flat.rgba[n])), 1) << "sample " << n;
    ++ties;
  }
  EXPECT_LT(ties, int(flat.rgba.size()) / 100);
  EXPECT_EQ(deep.rgba[0], 65535);  // over-bright red clamps
  EXPECT_EQ(deep.rgba[3], 65535);
}

TEST(ImageIo, ExrRoundTripIsBitExactFloat) {
  TempDir dir;
  Image image = testImage();
  image.pixels[1] = glm::vec4(3.75f, 1e-30f, 65504.5f, 0.123456789f);  // beyond half and 8 bits
  writeExrAtomic(dir / "linear.exr", image);
  const Image back = test::readExr(dir / "linear.exr");
  ASSERT_EQ(back.width, image.width);
  ASSERT_EQ(back.height, image.height);
  EXPECT_EQ(std::memcmp(back.pixels.data(), image.pixels.data(), image.pixels.size() * sizeof(glm::vec4)), 0);
  // Only the finished file is left: no temporary beside it.
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
}

TEST(ImageIo, FormatComesFromTheExtension) {
  EXPECT_EQ(imageFormatFor("a.png"), ImageFormat::png8);
  EXPECT_EQ(imageFormatFor("a.PNG", 16), ImageFormat::png16);
  EXPECT_EQ(imageFormatFor("dir.v2/a.exr"), ImageFormat::exr);
  EXPECT_EQ(imageFormatFor("a.EXR", 16), ImageFormat::exr);
  EXPECT_FALSE(imageFormatFor("a.jpg"));
  EXPECT_FALSE(imageFormatFor("png"));
}

TEST(ImageIo, AFailedWriteKeepsTheOldFileAndLeavesNoTemporary) {
  TempDir dir;
  writePngAtomic(dir / "keep.png", 1, 1, {1, 2, 3, 4});
  const std::string before = test::slurp(dir / "keep.png");
  EXPECT_THROW(writeFileAtomic(dir / "keep.png", "PNG",
                               [](const fs::path& tmp) {
                                 std::ofstream(tmp) << "half";
                                 throw Error("disk full");
                               }),
               Error);
  EXPECT_EQ(test::slurp(dir / "keep.png"), before);
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1);
  test::expectLoadError([&] { writeExrAtomic(dir / "no-such-dir" / "a.exr", Image(2, 2)); }, dir / "no-such-dir" / "a.exr",
                        "output folder");
}

// Ended by SIGTERM half way through writing (the writer raises it itself, so the signal
// surely falls inside the write), a process with removeTemporaryOnSignal leaves neither the
// output nor the temporary file, and dies of the signal as it would have.
TEST(ImageIo, ASignalDuringTheWriteRemovesTheTemporary) {
  TempDir dir;
  const fs::path out = dir / "sig.png";
  EXPECT_EXIT(
      {
        removeTemporaryOnSignal();
        writeFileAtomic(out, "PNG", [](const fs::path& tmp) {
          std::ofstream(tmp) << "half a PNG";
          std::raise(SIGTERM);
        });
        std::_Exit(0);
      },
      ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_EQ(std::distance(fs::directory_iterator(dir.path()), fs::directory_iterator{}), 0);
  // Without the handler the same kill leaves the hidden temporary (and still no output).
  EXPECT_EXIT(
      {
        std::signal(SIGTERM, SIG_DFL);
        writeFileAtomic(out, "PNG", [](const fs::path& tmp) {
          std::ofstream(tmp) << "half a PNG";
          std::raise(SIGTERM);
        });
        std::_Exit(0);
      },
      ::testing::KilledBySignal(SIGTERM), "");
  EXPECT_FALSE(fs::exists(out));
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.path().filename().string().rfind(".sig.png.tmp", 0) == 0;
  EXPECT_EQ(files, 1);
}

// Scene and TF files go through the same temporary file: a rename that fails (the target
// is a folder) leaves the folder as it was and no temporary; a write that succeeds
// replaces the old file whole.
TEST(ImageIo, SceneFilesAreWrittenAtomicallyToo) {
  TempDir dir;
  writeTextFileAtomic(dir / "scene.json", "{\"a\": 1}\n");
  writeTextFileAtomic(dir / "scene.json", "{\"b\": 2}\n");
  EXPECT_EQ(test::slurp(dir / "scene.json"), "{\"b\": 2}\n");
  fs::create_directories(dir / "taken.json" / "inside");
  test::expectLoadError([&] { writeTextFileAtomic(dir / "taken.json", "{}"); }, dir / "taken.json", "into place");
  EXPECT_TRUE(fs::is_directory(dir / "taken.json" / "inside"));
  int files = 0;
  for (const auto& e : fs::directory_iterator(dir.path())) files += e.is_regular_file();
  EXPECT_EQ(files, 1);  // scene.json only
}

// ---------------------------------------------------------------- turntable

TEST(Turntable, FrameZeroIsTheCameraAndHalfWayIsTheReflection) {
  ResolvedCamera start{{3.0, -7.0, 2.5}, {1.0, 0.5, -0.25}, glm::normalize(glm::dvec3(0.2, 0.1, 1.0)), 4.0};
  const ResolvedCamera zero = turntableCamera(start, 0, 12);
  EXPECT_EQ(zero.position, start.position);
  EXPECT_EQ(zero.target, start.target);
  EXPECT_EQ(zero.up, start.up);
  EXPECT_EQ(zero.ortho_height, start.ortho_height);
  // Half way round: the offset's part orthogonal to up is reversed, its part along up kept.
  const glm::dvec3 offset = start.position - start.target;
  const glm::dvec3 along = glm::dot(offset, start.up) * start.up;
  const glm::dvec3 half = turntableCamera(start, 6, 12).position - start.target;
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(half[a], (along - (offset - along))[a], 1e-12);
}

TEST(Turntable, EveryFrameKeepsDistanceAndHeightAndTurnsByTheSameAngle) {
  const glm::dvec3 up(0.0, 0.0, 1.0);
  ResolvedCamera start{{0.0, -10.0, 3.0}, {0.0, 0.0, 0.0}, up, 1.0};
  const int frames = 9;
  for (int k = 0; k < frames; ++k) {
    const ResolvedCamera c = turntableCamera(start, k, frames);
    EXPECT_EQ(c.target, start.target);
    EXPECT_EQ(c.up, start.up);
    EXPECT_NEAR(glm::length(c.position - c.target), glm::length(start.position - start.target), 1e-12) << k;
    EXPECT_NEAR(c.position.z, 3.0, 1e-12) << k;
    // Right-handed about +z from -y: the angle grows counter-clockwise seen from above.
    const double expected = -0.5 * glm::pi<double>() + 2.0 * glm::pi<double>() * k / frames;
    EXPECT_NEAR(c.position.x, 10.0 * std::cos(expected), 1e-12) << k;
    EXPECT_NEAR(c.position.y, 10.0 * std::sin(expected), 1e-12) << k;
  }
}

TEST(Turntable, HalfTurnOfAVolumeIsThePlainViewOfTheVolumeTurnedAboutUp) {
  // An asymmetric blob; seen from the opposite side it looks like the volume turned by
  // 180° about z (i -> nx-1-i, j -> ny-1-j) seen from the front.
  auto blob = [](int i, int j, int k) {
    return float(100.0 * std::exp(-((i - 4.0) * (i - 4.0) + (j - 9.0) * (j - 9.0) * 0.5 + (k - 6.0) * (k - 6.0)) / 18.0) +
                 2.0 * i);
  };
  const Volume v = test::proceduralVolume({16, 16, 12}, blob);
  const Volume turned = test::proceduralVolume({16, 16, 12}, [&](int i, int j, int k) { return blob(15 - i, 15 - j, k); });
  Scene s;
  s.render.jitter = false;
  s.image.width = 40;
  s.image.height = 32;
  s.tf.range = glm::dvec2(0.0, 130.0);
  s.camera.projection = Projection::orthographic;
  Scene orbit = s;
  setSceneCamera(orbit, turntableCamera(resolveCamera(s, v), 3, 6));
  const auto a = toRgba8(test::render(v, orbit)), b = toRgba8(test::render(turned, s));
  EXPECT_GE(psnr(a, b), 45.0);
  // And it is not the front view itself.
  EXPECT_LT(psnr(a, toRgba8(test::render(v, s))), 30.0);
}
