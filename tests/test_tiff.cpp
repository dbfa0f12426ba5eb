// Tests of the TIFF / OME-TIFF loader: stacks written here with libtiff itself in every
// voxel type, strip and tile layout and several compressions must read back voxel for
// voxel; physical sizes from OME-XML, ImageJ descriptions and resolution tags must come
// out in millimetres; bad files give one line naming the file, from the CLI too.
#include <gtest/gtest.h>
#include <tiffio.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <string>
#include <type_traits>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/volume.h"
#include "io/load_volume.h"
#include "test_support.h"

namespace fs = std::filesystem;
using namespace voxray;
using test::expectLoadError;
using test::TempDir;

// GCC 12 warns about members left to their default initializers in designated
// initializers (TiffSpec{.type = ...}), which is what they are for.
#pragma GCC diagnostic ignored "-Wmissing-field-initializers"

namespace {

// How a test stack is written.
struct TiffSpec {
  ScalarType type = ScalarType::u8;
  std::uint16_t compression = COMPRESSION_NONE;
  std::uint16_t predictor = PREDICTOR_NONE;
  std::uint32_t tile = 0;          // tile edge (a multiple of 16); 0: strips
  std::uint32_t rowsPerStrip = 2;  // the last strip is short for odd heights
  std::uint16_t samples = 1;       // 3: RGB
  std::string description;         // ImageDescription of the first page
  float xResolution = 0.0f, yResolution = 0.0f;
  std::uint16_t resolutionUnit = RESUNIT_NONE;
  std::uint32_t lastPageWidth = 0;  // 0: as the others
  const char* mode = "w";           // TIFFOpen mode: "wb" big-endian, "w8" BigTIFF
};

std::uint16_t sampleFormatOf(ScalarType type) {
  switch (type) {
    case ScalarType::i8: case ScalarType::i16: case ScalarType::i32: return SAMPLEFORMAT_INT;
    case ScalarType::f32: case ScalarType::f64: return SAMPLEFORMAT_IEEEFP;
    default: return SAMPLEFORMAT_UINT;
  }
}

// The test pattern: every voxel differs, so a wrong axis, page or byte order shows.
double pattern(int i, int j, int k, double bias) { return i + 10 * j + 100 * k + bias; }

// A pattern value as a sample of type T. Integer samples take it modulo their range: pages
// larger than the type's range (an 8-bit stack with 300 in its pattern) are written by tests
// that do not read the values back, and converting an out-of-range double straight to an
// integer is undefined behaviour (UBSan: float-cast-overflow).
template <typename T>
T sampleOf(double value) {
  if constexpr (std::is_integral_v<T>)
    return T(std::int64_t(value));  // integer to integer: modulo 2^bits since C++20
  else
    return T(value);
}

// Writes dims[2] pages of dims[0] x dims[1] samples holding pattern(i, j, k, bias).
void writeTiff(const fs::path& path, std::array<int, 3> dims, const TiffSpec& spec, double bias = 0.0) {
  TIFF* tif = TIFFOpen(path.c_str(), spec.mode);
  ASSERT_NE(tif, nullptr) << path;
  visitScalarType(spec.type, [&](auto tag) {
    using T = decltype(tag);
    for (int k = 0; k < dims[2]; ++k) {
      const std::uint32_t w = k == dims[2] - 1 && spec.lastPageWidth ? spec.lastPageWidth : std::uint32_t(dims[0]);
      const std::uint32_t h = std::uint32_t(dims[1]);
      TIFFSetField(tif, TIFFTAG_IMAGEWIDTH, w);
      TIFFSetField(tif, TIFFTAG_IMAGELENGTH, h);
      TIFFSetField(tif, TIFFTAG_BITSPERSAMPLE, std::uint16_t(8 * sizeof(T)));
      TIFFSetField(tif, TIFFTAG_SAMPLESPERPIXEL, spec.samples);
      TIFFSetField(tif, TIFFTAG_SAMPLEFORMAT, sampleFormatOf(spec.type));
      TIFFSetField(tif, TIFFTAG_PHOTOMETRIC, spec.samples == 3 ? PHOTOMETRIC_RGB : PHOTOMETRIC_MINISBLACK);
      TIFFSetField(tif, TIFFTAG_PLANARCONFIG, PLANARCONFIG_CONTIG);
      TIFFSetField(tif, TIFFTAG_COMPRESSION, spec.compression);
      if (spec.predictor != PREDICTOR_NONE) TIFFSetField(tif, TIFFTAG_PREDICTOR, spec.predictor);
      if (dims[2] > 1) {
        TIFFSetField(tif, TIFFTAG_SUBFILETYPE, FILETYPE_PAGE);
        TIFFSetField(tif, TIFFTAG_PAGENUMBER, std::uint16_t(k), std::uint16_t(dims[2]));
      }
      if (k == 0 && !spec.description.empty()) TIFFSetField(tif, TIFFTAG_IMAGEDESCRIPTION, spec.description.c_str());
      if (spec.xResolution > 0.0f) {
        TIFFSetField(tif, TIFFTAG_XRESOLUTION, spec.xResolution);
        TIFFSetField(tif, TIFFTAG_YRESOLUTION, spec.yResolution);
        TIFFSetField(tif, TIFFTAG_RESOLUTIONUNIT, spec.resolutionUnit);
      }
      std::vector<T> page(std::size_t(w) * h * spec.samples);
      for (std::uint32_t j = 0; j < h; ++j)
        for (std::uint32_t i = 0; i < w; ++i)
          for (std::uint16_t c = 0; c < spec.samples; ++c)
            page[(std::size_t(j) * w + i) * spec.samples + c] = sampleOf<T>(pattern(int(i), int(j), k, bias));
      const std::size_t pixel = sizeof(T) * spec.samples;
      if (spec.tile) {
        TIFFSetField(tif, TIFFTAG_TILEWIDTH, spec.tile);
        TIFFSetField(tif, TIFFTAG_TILELENGTH, spec.tile);
        std::vector<T> tile(std::size_t(spec.tile) * spec.tile * spec.samples);
        for (std::uint32_t y = 0; y < h; y += spec.tile)
          for (std::uint32_t x = 0; x < w; x += spec.tile) {
            std::fill(tile.begin(), tile.end(), T(0));  // edge tiles are padded
            for (std::uint32_t r = 0; r < spec.tile && y + r < h; ++r)
              for (std::uint32_t c = 0; c < spec.tile && x + c < w; ++c)
                std::memcpy(&tile[(std::size_t(r) * spec.tile + c) * spec.samples],
                            &page[(std::size_t(y + r) * w + x + c) * spec.samples], pixel);
            ASSERT_GE(TIFFWriteEncodedTile(tif, TIFFComputeTile(tif, x, y, 0, 0), tile.data(),
                                           tmsize_t(tile.size() * sizeof(T))), 0);
          }
      } else {
        TIFFSetField(tif, TIFFTAG_ROWSPERSTRIP, spec.rowsPerStrip);
        for (std::uint32_t y = 0; y < h; y += spec.rowsPerStrip) {
          const std::uint32_t rows = std::min(spec.rowsPerStrip, h - y);
          ASSERT_GE(TIFFWriteEncodedStrip(tif, TIFFComputeStrip(tif, y, 0), &page[std::size_t(y) * w * spec.samples],
                                          tmsize_t(rows * w * pixel)), 0);
        }
      }
      ASSERT_EQ(TIFFWriteDirectory(tif), 1);
    }
  });
  TIFFClose(tif);
}

void expectPattern(const Volume& v, std::array<int, 3> dims, ScalarType type, double bias) {
  ASSERT_EQ(v.dims, (std::array<std::int64_t, 3>{dims[0], dims[1], dims[2]}));
  ASSERT_EQ(v.type, type) << scalarTypeName(v.type);
  for (int k = 0; k < dims[2]; ++k)
    for (int j = 0; j < dims[1]; ++j)
      for (int i = 0; i < dims[0]; ++i)
        ASSERT_EQ(v.voxelValue(i, j, k), pattern(i, j, k, bias)) << "voxel " << i << ", " << j << ", " << k;
  EXPECT_EQ(v.range[0], pattern(0, 0, 0, bias));
  EXPECT_EQ(v.range[1], pattern(dims[0] - 1, dims[1] - 1, dims[2] - 1, bias));
}

void expectSpacing(const Volume& v, glm::dvec3 mm) {
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(v.spacing[a], mm[a], 1e-12 * mm[a]) << "axis " << a;
}

// OME-XML as Bio-Formats writes it, with `attributes` added to Pixels.
std::string omeXml(std::array<int, 3> dims, int sizeC, int sizeT, const std::string& attributes) {
  return R"(<?xml version="1.0" encoding="UTF-8"?>)"
         R"(<OME xmlns="http://www.openmicroscopy.org/Schemas/OME/2016-06"><Image ID="Image:0" Name="stack">)"
         R"(<Pixels ID="Pixels:0" DimensionOrder="XYZCT" Type="uint16" SizeX=")" +
         std::to_string(dims[0]) + "\" SizeY=\"" + std::to_string(dims[1]) + "\" SizeZ=\"" + std::to_string(dims[2]) +
         "\" SizeC=\"" + std::to_string(sizeC) + "\" SizeT=\"" + std::to_string(sizeT) + "\" " + attributes +
         R"(><Channel ID="Channel:0:0" SamplesPerPixel="1"/><TiffData/></Pixels></Image></OME>)";
}

}  // namespace

TEST(Tiff, EveryTypeLayoutAndCompressionReadsBackExactly) {
  TempDir dir;
  struct Case {
    const char* name;
    TiffSpec spec;
    std::array<int, 3> dims;
    double bias;
  };
  const std::array<int, 3> small{5, 4, 2}, large{20, 18, 3};  // 20 x 18: partial edge tiles of 16
  const Case cases[] = {
      {"u8 strips", {.type = ScalarType::u8}, small, 0.0},
      {"i8 packbits", {.type = ScalarType::i8, .compression = COMPRESSION_PACKBITS}, small, -100.0},
      {"u16 lzw predictor", {.type = ScalarType::u16, .compression = COMPRESSION_LZW, .predictor = PREDICTOR_HORIZONTAL},
       large, 1000.0},
      {"i16 deflate", {.type = ScalarType::i16, .compression = COMPRESSION_ADOBE_DEFLATE}, large, -300.0},
      {"u32", {.type = ScalarType::u32, .rowsPerStrip = 7}, large, 70000.0},
      {"i32 lzw", {.type = ScalarType::i32, .compression = COMPRESSION_LZW}, large, -70000.0},
      {"f32 deflate float predictor",
       {.type = ScalarType::f32, .compression = COMPRESSION_ADOBE_DEFLATE, .predictor = PREDICTOR_FLOATINGPOINT},
       large, 0.25},
      {"f64", {.type = ScalarType::f64, .rowsPerStrip = 18}, large, -0.5},
      {"u16 tiled deflate", {.type = ScalarType::u16, .compression = COMPRESSION_ADOBE_DEFLATE, .tile = 16}, large, 0.0},
      {"f32 tiled lzw", {.type = ScalarType::f32, .compression = COMPRESSION_LZW, .tile = 16}, large, 0.75},
      {"i16 big-endian", {.type = ScalarType::i16, .mode = "wb"}, large, -300.0},
      {"f32 big-endian tiled", {.type = ScalarType::f32, .tile = 16, .mode = "wb"}, large, 0.5},
      {"u16 BigTIFF deflate", {.type = ScalarType::u16, .compression = COMPRESSION_ADOBE_DEFLATE, .mode = "w8"}, large, 7.0},
  };
  for (const Case& c : cases) {
    SCOPED_TRACE(c.name);
    const fs::path path = dir / (std::string(c.name) + ".tif");
    writeTiff(path, c.dims, c.spec, c.bias);
    Volume v = loadVolume(path);
    expectPattern(v, c.dims, c.spec.type, c.bias);
    expectSpacing(v, glm::dvec3(1.0));  // no resolution tags: 1 mm by convention
    EXPECT_EQ(v.source, path.string());
  }
}

TEST(Tiff, SinglePageIsOneSliceAndEveryExtensionDispatches) {
  TempDir dir;
  for (const char* name : {"one.tif", "one.TIFF", "one.ome.tif", "one.ome.tiff"}) {
    writeTiff(dir / name, {7, 3, 1}, {.type = ScalarType::u16});
    expectPattern(loadVolume(dir / name), {7, 3, 1}, ScalarType::u16, 0.0);
  }
}

TEST(Tiff, OmeTiffPhysicalSizesInMillimetres) {
  TempDir dir;
  const std::array<int, 3> dims{6, 5, 4};
  // OME's default unit is the micrometre.
  writeTiff(dir / "um.ome.tif", dims,
            {.type = ScalarType::u16, .description = omeXml(dims, 1, 1, R"(PhysicalSizeX="0.5" PhysicalSizeY="0.5" PhysicalSizeZ="2")")});
  Volume v = loadVolume(dir / "um.ome.tif");
  expectPattern(v, dims, ScalarType::u16, 0.0);
  expectSpacing(v, {0.0005, 0.0005, 0.002});
  // Explicit units, one per axis; a missing z size is the x size.
  writeTiff(dir / "units.ome.tiff", dims,
            {.type = ScalarType::u8,
             .description = omeXml(dims, 1, 1,
                                   "PhysicalSizeX=\"250\" PhysicalSizeXUnit=\"nm\" PhysicalSizeY=\"0.3\" "
                                   "PhysicalSizeYUnit=\"mm\"")});
  expectSpacing(loadVolume(dir / "units.ome.tiff"), {0.00025, 0.3, 0.00025});
  writeTiff(dir / "z.ome.tif", dims,
            {.type = ScalarType::u8,
             .description = omeXml(dims, 1, 1, "PhysicalSizeX=\"1\" PhysicalSizeY=\"1\" PhysicalSizeZ=\"0.01\" "
                                               "PhysicalSizeZUnit=\"cm\"")});
  expectSpacing(loadVolume(dir / "z.ome.tif"), {0.001, 0.001, 0.1});
}

TEST(Tiff, ImageJDescriptionGivesUnitAndZSpacing) {
  TempDir dir;
  // ImageJ writes ResolutionUnit NONE, pixels per `unit` in the resolution tags, and the
  // z step as `spacing`.
  writeTiff(dir / "imagej.tif", {4, 3, 3},
            {.type = ScalarType::u16,
             .description = "ImageJ=1.54f\nimages=3\nslices=3\nunit=micron\nspacing=2.5\nloop=false\n",
             .xResolution = 4.0f, .yResolution = 2.0f});
  Volume v = loadVolume(dir / "imagej.tif");
  expectPattern(v, {4, 3, 3}, ScalarType::u16, 0.0);
  expectSpacing(v, {0.00025, 0.0005, 0.0025});
  writeTiff(dir / "imagej-mm.tif", {4, 3, 3},
            {.type = ScalarType::u8, .description = "ImageJ=1.54f\nimages=3\nslices=3\nunit=mm\nspacing=1.5\n",
             .xResolution = 2.0f, .yResolution = 2.0f});
  expectSpacing(loadVolume(dir / "imagej-mm.tif"), {0.5, 0.5, 1.5});
}

TEST(Tiff, ResolutionTagsInCentimetresAndInches) {
  TempDir dir;
  writeTiff(dir / "cm.tif", {4, 3, 2},
            {.xResolution = 100.0f, .yResolution = 50.0f, .resolutionUnit = RESUNIT_CENTIMETER});
  expectSpacing(loadVolume(dir / "cm.tif"), {0.1, 0.2, 0.1});  // z: the x size
  writeTiff(dir / "inch.tif", {4, 3, 2}, {.xResolution = 254.0f, .yResolution = 127.0f, .resolutionUnit = RESUNIT_INCH});
  expectSpacing(loadVolume(dir / "inch.tif"), {0.1, 0.2, 0.1});
  // Unit "none" is only an aspect ratio: 1 mm by convention.
  writeTiff(dir / "none.tif", {4, 3, 2}, {.xResolution = 3.0f, .yResolution = 3.0f, .resolutionUnit = RESUNIT_NONE});
  expectSpacing(loadVolume(dir / "none.tif"), {1.0, 1.0, 1.0});
}

// Bad files, each with the words its error must hold.
struct BadTiff {
  std::string name, mentions;
};

std::vector<BadTiff> writeBadTiffs(const TempDir& dir) {
  std::vector<BadTiff> bad;
  const std::array<int, 3> dims{20, 18, 3};
  writeTiff(dir / "whole.tif", dims, {.type = ScalarType::u16, .compression = COMPRESSION_ADOBE_DEFLATE});
  const std::string whole = test::slurp(dir / "whole.tif");
  for (int percent : {20, 50, 90}) {
    const std::string name = "truncated" + std::to_string(percent) + ".tif";
    std::ofstream(dir / name, std::ios::binary) << whole.substr(0, whole.size() * std::size_t(percent) / 100);
    bad.push_back({name, "truncated"});
  }
  writeTiff(dir / "sizes.tif", dims, {.lastPageWidth = 19});
  bad.push_back({"sizes.tif", "page 3"});
  writeTiff(dir / "rgb.tif", {4, 3, 1}, {.samples = 3});
  bad.push_back({"rgb.tif", "RGB"});
  std::ofstream(dir / "garbage.tif", std::ios::binary) << "this is not a TIFF file, only text with a .tif name\n";
  bad.push_back({"garbage.tif", "TIFF"});
  bad.push_back({"absent.tif", "no such file"});
  writeTiff(dir / "channels.ome.tif", {4, 3, 2}, {.description = omeXml({4, 3, 1}, 2, 1, "")});
  bad.push_back({"channels.ome.tif", "SizeC = 2"});
  writeTiff(dir / "times.ome.tif", {4, 3, 2}, {.description = omeXml({4, 3, 1}, 1, 2, "")});
  bad.push_back({"times.ome.tif", "SizeT = 2"});
  writeTiff(dir / "pages.ome.tif", {4, 3, 2}, {.description = omeXml({4, 3, 5}, 1, 1, "")});
  bad.push_back({"pages.ome.tif", "SizeZ = 5"});
  writeTiff(dir / "unit.ome.tif", {4, 3, 2},
            {.description = omeXml({4, 3, 2}, 1, 1, R"(PhysicalSizeX="1" PhysicalSizeXUnit="parsec")")});
  bad.push_back({"unit.ome.tif", "parsec"});
  writeTiff(dir / "hyperstack.tif", {4, 3, 2}, {.description = "ImageJ=1.54f\nimages=2\nchannels=2\nhyperstack=true\n"});
  bad.push_back({"hyperstack.tif", "channels"});
  return bad;
}

TEST(Tiff, BadFilesGiveOneLineNamingTheFile) {
  TempDir dir;
  for (const BadTiff& b : writeBadTiffs(dir)) {
    SCOPED_TRACE(b.name);
    expectLoadError([&] { loadVolume(dir / b.name); }, dir / b.name, b.mentions);
  }
}

TEST(Tiff, BadFilesFailTheCliWithExitCodeOne) {
  TempDir dir;
  for (const BadTiff& b : writeBadTiffs(dir)) {
    SCOPED_TRACE(b.name);
    const fs::path out = dir / "out.png";
    test::expectCliFailure("render '" + (dir / b.name).string() + "' -o '" + out.string() + "' --size 8x8", dir.path(), 1,
                           (dir / b.name).string(), out);
  }
}

TEST(Tiff, InfoOnAnOmeTiff) {
  TempDir dir;
  const std::array<int, 3> dims{6, 5, 4};
  writeTiff(dir / "cells.ome.tif", dims,
            {.type = ScalarType::u16, .compression = COMPRESSION_LZW,
             .description = omeXml(dims, 1, 1, R"(PhysicalSizeX="0.5" PhysicalSizeY="0.5" PhysicalSizeZ="2")")});
  test::CommandResult r = test::runVoxray("info '" + (dir / "cells.ome.tif").string() + "' --json", dir.path());
  ASSERT_EQ(r.exit_code, 0) << r.err;
  auto j = nlohmann::json::parse(r.out);
  EXPECT_EQ(j["dims"], nlohmann::json({6, 5, 4}));
  EXPECT_EQ(j["type"], "uint16");
  EXPECT_NEAR(j["spacing"][0].get<double>(), 0.0005, 1e-15);
  EXPECT_NEAR(j["spacing"][1].get<double>(), 0.0005, 1e-15);
  EXPECT_NEAR(j["spacing"][2].get<double>(), 0.002, 1e-15);
  EXPECT_EQ(j["range"], nlohmann::json({0.0, pattern(5, 4, 3, 0.0)}));
}
