// Tests of the volume loaders (src/io): the real volumes of ../shared/data, round trips of
// small synthetic files written here, and bad input, which must give one-line errors.
#include <gtest/gtest.h>
#include <nifti/nifti1.h>
#include <nifti/nifti2.h>
#include <unistd.h>
#include <zlib.h>

#include <bit>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <functional>
#include <limits>
#include <numbers>
#include <string>
#include <vector>

#include "core/error.h"
#include "core/memory_budget.h"
#include "core/volume.h"
#include "io/compression.h"
#include "io/load_volume.h"
#include "test_support.h"

namespace fs = std::filesystem;
using namespace voxray;
using voxray::test::expectLoadError;
using voxray::test::kSharedData;
using voxray::test::TempDir;

namespace {

// ---------------------------------------------------------------- helpers

using Bytes = std::vector<unsigned char>;

void writeFile(const fs::path& path, const std::string& text) {
  std::ofstream out(path, std::ios::binary);
  out.write(text.data(), std::streamsize(text.size()));
}
void writeFile(const fs::path& path, const Bytes& bytes) {
  std::ofstream out(path, std::ios::binary);
  out.write(reinterpret_cast<const char*>(bytes.data()), std::streamsize(bytes.size()));
}
Bytes concat(Bytes a, const Bytes& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}
Bytes toBytes(const std::string& text) { return Bytes(text.begin(), text.end()); }

// gzip (windowBits 31) or zlib (15) compression of `data`.
Bytes deflateBytes(const Bytes& data, bool gzipWrapper) {
  z_stream z{};
  EXPECT_EQ(deflateInit2(&z, 6, Z_DEFLATED, gzipWrapper ? 31 : 15, 8, Z_DEFAULT_STRATEGY), Z_OK);
  Bytes out(deflateBound(&z, uLong(data.size())) + 32);
  z.next_in = const_cast<unsigned char*>(data.data());
  z.avail_in = uInt(data.size());
  z.next_out = out.data();
  z.avail_out = uInt(out.size());
  EXPECT_EQ(deflate(&z, Z_FINISH), Z_STREAM_END);
  out.resize(z.total_out);
  deflateEnd(&z);
  return out;
}

// The synthetic test volume: 5 x 4 x 3 voxels, value(i,j,k) = i + 5j + 20k + bias, so every
// voxel differs and a wrong axis order or byte order shows at once.
constexpr std::array<std::int64_t, 3> kDims{5, 4, 3};
constexpr int kVoxels = 5 * 4 * 3;
double patternValue(int index, double bias) {
  int i = index % 5, j = (index / 5) % 4, k = index / 20;
  return i + 5 * j + 20 * k + bias;
}

// The pattern as bytes of T in the chosen byte order.
template <typename T>
Bytes patternBytes(bool bigEndian, double bias = 0.0) {
  Bytes out;
  for (int n = 0; n < kVoxels; ++n) {
    T value = T(patternValue(n, bias));
    unsigned char raw[sizeof(T)];
    std::memcpy(raw, &value, sizeof(T));
    if (bigEndian != (std::endian::native == std::endian::big)) std::reverse(raw, raw + sizeof(T));
    out.insert(out.end(), raw, raw + sizeof(T));
  }
  return out;
}

void expectPattern(const Volume& v, ScalarType type, double bias = 0.0, double scale = 1.0, double offset = 0.0) {
  ASSERT_EQ(v.dims, kDims);
  ASSERT_EQ(v.type, type);
  ASSERT_EQ(v.data.size(), v.byteCount());
  for (int n = 0; n < kVoxels; ++n) {
    int i = n % 5, j = (n / 5) % 4, k = n / 20;
    ASSERT_NEAR(v.voxelValue(i, j, k), patternValue(n, bias) * scale + offset, 1e-5) << "voxel " << n;
  }
  EXPECT_NEAR(v.range.x, patternValue(0, bias) * scale + offset, 1e-5);
  EXPECT_NEAR(v.range.y, patternValue(kVoxels - 1, bias) * scale + offset, 1e-5);
}

void expectVec(const glm::dvec3& actual, const glm::dvec3& expected, double tolerance = 1e-9) {
  for (int a = 0; a < 3; ++a) EXPECT_NEAR(actual[a], expected[a], tolerance) << "component " << a;
}

// A rotation of `degrees` about z, as the direction matrix (columns = index axes).
glm::dmat3 rotationZ(double degrees) {
  double r = degrees * std::numbers::pi / 180.0;
  return glm::dmat3(glm::dvec3(std::cos(r), std::sin(r), 0), glm::dvec3(-std::sin(r), std::cos(r), 0),
                    glm::dvec3(0, 0, 1));
}

void expectDirection(const Volume& v, const glm::dmat3& expected, double tolerance = 1e-6) {
  for (int c = 0; c < 3; ++c)
    for (int r = 0; r < 3; ++r) EXPECT_NEAR(v.direction[c][r], expected[c][r], tolerance) << "column " << c << " row " << r;
}

// The LIDC chest CT as the data README lists it; the vtk.js original and the bundled
// NRRD made from it must both match.
void expectLidcChestGeometry(const Volume& v) {
  EXPECT_EQ(v.dims, (std::array<std::int64_t, 3>{256, 256, 133}));
  EXPECT_EQ(v.type, ScalarType::u8);
  expectVec(v.spacing, {1.40625, 1.40625, 2.5});
  expectVec(v.origin, {0, 0, 0});
  expectDirection(v, glm::dmat3(1.0));
  EXPECT_EQ(v.range, glm::dvec2(0, 255));
}

// ---------------------------------------------------------------- real data

TEST(VtkJsRealData, LidcChestCt) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume v = loadVtkJs(kSharedData / "lidc2-chest-ct/LIDC2.vti");
  expectLidcChestGeometry(v);
}

TEST(VtkJsRealData, HeadsqKeepsItsThirtyDegreeRotation) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume v = loadVtkJs(kSharedData / "vtk-headsq/headsq.vti/index.json");  // index.json path works too
  EXPECT_EQ(v.dims, (std::array<std::int64_t, 3>{64, 64, 93}));
  EXPECT_EQ(v.type, ScalarType::i16);
  expectVec(v.spacing, {3.2, 3.2, 1.5});
  EXPECT_EQ(v.range, glm::dvec2(0, 3926));
  // vtk.js stores [0.866, 0.5, 0, -0.5, 0.866, 0, 0, 0, 1] column-major: the i axis points
  // 30 degrees from world x toward world y.
  expectDirection(v, rotationZ(30.0), 1e-4);
  EXPECT_NEAR(glm::length(v.direction[0]), 1.0, 1e-12);
  EXPECT_GT(v.direction[0].y, 0.0);
}

TEST(NiftiRealData, Colin27Head) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume v = loadNifti(kSharedData / "colin27-mri-head/ch2.nii.gz");
  EXPECT_EQ(v.dims, (std::array<std::int64_t, 3>{181, 217, 181}));
  EXPECT_EQ(v.type, ScalarType::u8);
  expectVec(v.spacing, {1, 1, 1});
  expectVec(v.origin, {-90, -125, -71});  // from the sform (the qform is not set)
  expectDirection(v, glm::dmat3(1.0));
  EXPECT_EQ(v.range, glm::dvec2(0, 254));
}

TEST(NiftiRealData, Colin27Brain05mm) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume v = loadNifti(kSharedData / "colin27-brain-0.5mm/ch2better.nii.gz");
  EXPECT_EQ(v.dims, (std::array<std::int64_t, 3>{301, 370, 316}));
  EXPECT_EQ(v.type, ScalarType::u8);
  expectVec(v.spacing, {0.5, 0.5, 0.5});
  expectVec(v.origin, {-75, -107, -69.5});
  EXPECT_EQ(v.range, glm::dvec2(0, 130));
}

TEST(VtkLegacyRealData, HeartAscii) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume v = loadVtkLegacy(kSharedData / "vtk-heart/heart.vtk");
  EXPECT_EQ(v.dims, (std::array<std::int64_t, 3>{32, 32, 12}));
  EXPECT_EQ(v.type, ScalarType::f32);
  expectVec(v.spacing, {1, 1, 4});
  expectVec(v.origin, {0, 0, 0});
  EXPECT_EQ(v.range, glm::dvec2(0, 255));
}

TEST(RawRealData, InvesaliusCraniumCt) {
  SKIP_WITHOUT_SHARED_DATA();
  RawLayout layout;
  layout.dims = {256, 256, 108};
  layout.type = ScalarType::i16;
  layout.big_endian = false;
  layout.spacing = {0.957031, 0.957031, 1.5};  // from main.plist, as the README lists it
  Volume v = loadRaw(kSharedData / "invesalius-cranium-ct/extracted/matrix.dat", layout);
  EXPECT_EQ(v.dims, layout.dims);
  EXPECT_EQ(v.type, ScalarType::i16);
  expectVec(v.spacing, layout.spacing);
  EXPECT_EQ(v.range, glm::dvec2(-1024, 2986));
}

TEST(RawRealData, VolpackBrainsmallAfter62ByteHeader) {
  SKIP_WITHOUT_SHARED_DATA();
  RawLayout layout;
  layout.dims = {128, 128, 84};
  layout.type = ScalarType::u8;
  layout.offset = 62;
  Volume v = loadRaw(kSharedData / "volpack-brainsmall/brainsmall.den", layout);
  EXPECT_EQ(v.dims, layout.dims);
  EXPECT_EQ(v.type, ScalarType::u8);
  expectVec(v.spacing, {1, 1, 1});
  EXPECT_EQ(v.range, glm::dvec2(0, 202));
}

TEST(IoDispatch, PicksTheLoaderByExtensionOrFolder) {
  SKIP_WITHOUT_SHARED_DATA();
  EXPECT_EQ(loadVolume(kSharedData / "vtk-heart/heart.vtk").dims, (std::array<std::int64_t, 3>{32, 32, 12}));
  EXPECT_EQ(loadVolume(kSharedData / "colin27-mri-head/ch2.nii.gz").dims,
            (std::array<std::int64_t, 3>{181, 217, 181}));
  EXPECT_EQ(loadVolume(kSharedData / "vtk-headsq/headsq.vti").type, ScalarType::i16);
  EXPECT_EQ(loadVolume(kSharedData / "vtk-headsq/headsq.vti/index.json").type, ScalarType::i16);
  RawLayout layout;
  layout.dims = {128, 128, 84};
  layout.offset = 62;
  Volume v = loadVolume(kSharedData / "volpack-brainsmall/brainsmall.den", layout);
  EXPECT_EQ(v.source, (kSharedData / "volpack-brainsmall/brainsmall.den").string());
}

// ---------------------------------------------------------------- dispatch errors

TEST(IoDispatch, MissingFileSaysNoSuchFile) {
  TempDir dir;
  expectLoadError([&] { loadVolume(dir / "absent.nrrd"); }, dir / "absent.nrrd", "no such file");
}

TEST(IoDispatch, UnknownExtensionListsTheFormats) {
  TempDir dir;
  writeFile(dir / "volume.xyz", std::string("hello"));
  expectLoadError([&] { loadVolume(dir / "volume.xyz"); }, dir / "volume.xyz", ".nrrd");
  expectLoadError([&] { loadVolume(dir.path()); }, dir.path(), "index.json");
}

// ---------------------------------------------------------------- compression helper

TEST(IoCompression, InflatesZlibAndGzipToTheExactSize) {
  Bytes data = patternBytes<std::int16_t>(false);
  for (bool gzip : {false, true}) {
    Bytes packed = deflateBytes(data, gzip);
    auto out = io::inflateExact(std::as_bytes(std::span(packed)), data.size(), "x.gz");
    ASSERT_EQ(out.size(), data.size());
    EXPECT_EQ(std::memcmp(out.data(), data.data(), data.size()), 0);
  }
}

TEST(IoCompression, ReportsTruncationAndExcessAndGarbage) {
  Bytes data(1000, 7);
  Bytes packed = deflateBytes(data, true);
  // Declared size larger than the stream: truncated.
  expectLoadError([&] { io::inflateExact(std::as_bytes(std::span(packed)), 2000, "a.gz"); }, "a.gz", "truncated");
  // Declared size smaller: stops there and reports the disagreement.
  expectLoadError([&] { io::inflateExact(std::as_bytes(std::span(packed)), 500, "b.gz"); }, "b.gz", "more than");
  // Cut stream.
  Bytes cut(packed.begin(), packed.begin() + std::ptrdiff_t(packed.size() / 2));
  expectLoadError([&] { io::inflateExact(std::as_bytes(std::span(cut)), 1000, "c.gz"); }, "c.gz", "truncated");
  Bytes garbage(100, 0x55);
  expectLoadError([&] { io::inflateExact(std::as_bytes(std::span(garbage)), 1000, "d.gz"); }, "d.gz", "corrupt");
}

TEST(IoCompression, FollowsConcatenatedGzipMembers) {
  Bytes first(300, 1), second(200, 2);
  Bytes packed = concat(deflateBytes(first, true), deflateBytes(second, true));
  auto out = io::inflateExact(std::as_bytes(std::span(packed)), 500, "m.gz");
  EXPECT_EQ(out[299], std::byte{1});
  EXPECT_EQ(out[300], std::byte{2});
}

// ---------------------------------------------------------------- raw

TEST(RawRoundTrip, BigEndianInt16WithOffset) {
  TempDir dir;
  writeFile(dir / "v.raw", concat(Bytes(17, 0xee), patternBytes<std::int16_t>(true, -30)));
  RawLayout layout;
  layout.dims = kDims;
  layout.type = ScalarType::i16;
  layout.big_endian = true;
  layout.offset = 17;
  layout.spacing = {0.5, 2, 3};
  Volume v = loadRaw(dir / "v.raw", layout);
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {0.5, 2, 3});
}

TEST(RawBadInput, MissingShortAbsurdAndNegative) {
  TempDir dir;
  RawLayout layout;
  layout.dims = kDims;
  layout.type = ScalarType::f32;
  expectLoadError([&] { loadRaw(dir / "none.raw", layout); }, dir / "none.raw", "no such file");
  writeFile(dir / "short.raw", patternBytes<float>(false));
  layout.offset = 4;  // pushes the last voxel past the end
  expectLoadError([&] { loadRaw(dir / "short.raw", layout); }, dir / "short.raw", "too small");
  layout.offset = 0;
  layout.dims = {100000, 100000, 100000};
  expectLoadError([&] { loadRaw(dir / "short.raw", layout); }, dir / "short.raw", "memory budget");
  layout.dims = {5, -4, 3};
  expectLoadError([&] { loadRaw(dir / "short.raw", layout); }, dir / "short.raw", "positive");
  layout.dims = {std::int64_t(1) << 62, 4, 4};  // the product overflows 64 bits
  expectLoadError([&] { loadRaw(dir / "short.raw", layout); }, dir / "short.raw", "memory budget");
}

// ---------------------------------------------------------------- NRRD

std::string nrrdHeader(const std::string& type, const std::string& encoding, const std::string& extra) {
  return "NRRD0004\n# written by test_io\ntype: " + type + "\ndimension: 3\nsizes: 5 4 3\nencoding: " + encoding +
         "\n" + extra;
}

TEST(NrrdRoundTrip, RawWithSpaceDirectionsAndOrigin) {
  TempDir dir;
  // i axis along (0,2,0), j along (-1.5,0,0), k along (0,0,0.5): spacing 2, 1.5, 0.5.
  std::string header = nrrdHeader("short", "raw",
                                  "endian: little\nspace dimension: 3\n"
                                  "space directions: (0,2,0) (-1.5,0,0) (0,0,0.5)\n"
                                  "space origin: (10,-20,30.5)\n\n");
  writeFile(dir / "v.nrrd", concat(toBytes(header), patternBytes<std::int16_t>(false, -30)));
  Volume v = loadNrrd(dir / "v.nrrd");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {2, 1.5, 0.5});
  expectVec(v.origin, {10, -20, 30.5});
  expectDirection(v, glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1)));
  EXPECT_EQ(v.source, (dir / "v.nrrd").string());
}

TEST(NrrdRoundTrip, TrailingBytesAreIgnoredQuietly) {
  TempDir dir;
  writeFile(dir / "v.nrrd", concat(toBytes(nrrdHeader("short", "raw", "endian: little\n\n")),
                                   concat(patternBytes<std::int16_t>(false), Bytes(64, 0))));
  ::testing::internal::CaptureStderr();
  Volume v = loadNrrd(dir / "v.nrrd");
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");  // teem warns "not at EOF" unless silenced
  expectPattern(v, ScalarType::i16);
}

// teem inflates a gzip NRRD into a buffer of the declared size and stops there: a stream
// that holds more (here 1000 bytes more) gives the declared voxels, nothing is read past them.
TEST(NrrdRoundTrip, GzipStreamLongerThanDeclaredStopsAtTheDeclaredSize) {
  TempDir dir;
  writeFile(dir / "v.nrrd", concat(toBytes(nrrdHeader("short", "gzip", "endian: little\n\n")),
                                   deflateBytes(concat(patternBytes<std::int16_t>(false), Bytes(1000, 7)), true)));
  ::testing::internal::CaptureStderr();
  Volume v = loadNrrd(dir / "v.nrrd");
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  expectPattern(v, ScalarType::i16);
}

TEST(NrrdRoundTrip, GzipBigEndianFloat) {
  TempDir dir;
  std::string header = nrrdHeader("float", "gzip",
                                  "endian: big\nspace: left-posterior-superior\n"
                                  "space directions: (1,0,0) (0,1,0) (0,0,2.5)\nspace origin: (0,0,0)\n\n");
  writeFile(dir / "v.nrrd", concat(toBytes(header), deflateBytes(patternBytes<float>(true, 0.25), true)));
  Volume v = loadVolume(dir / "v.nrrd");
  expectPattern(v, ScalarType::f32, 0.25);
  expectVec(v.spacing, {1, 1, 2.5});
}

TEST(NrrdRoundTrip, DetachedHeaderWithAxisSpacings) {
  TempDir dir;
  std::string header = nrrdHeader("uchar", "raw", "spacings: 0.7 0.8 0.9\ndata file: v.raw\n");
  writeFile(dir / "v.nhdr", header);
  writeFile(dir / "v.raw", patternBytes<std::uint8_t>(false));
  Volume v = loadVolume(dir / "v.nhdr");
  expectPattern(v, ScalarType::u8);
  expectVec(v.spacing, {0.7, 0.8, 0.9});
  expectVec(v.origin, {0, 0, 0});
}

TEST(NrrdRoundTrip, SizeOneNonSpatialAxisIsDropped) {
  TempDir dir;
  std::string header =
      "NRRD0004\ntype: uint16\ndimension: 4\nsizes: 1 5 4 3\nkinds: scalar space space space\nendian: little\n"
      "encoding: raw\nspace dimension: 3\nspace directions: none (1,0,0) (0,1,0) (0,0,1)\n\n";
  writeFile(dir / "v.nrrd", concat(toBytes(header), patternBytes<std::uint16_t>(false)));
  expectPattern(loadNrrd(dir / "v.nrrd"), ScalarType::u16);
}

TEST(NrrdBadInput, EachFailureIsOneLineNamingTheFile) {
  TempDir dir;
  const Bytes voxels = patternBytes<std::int16_t>(false);
  expectLoadError([&] { loadNrrd(dir / "none.nrrd"); }, dir / "none.nrrd", "no such file");

  writeFile(dir / "garbage.nrrd", std::string("this is not\na nrrd file\n\x01\x02"));
  expectLoadError([&] { loadNrrd(dir / "garbage.nrrd"); }, dir / "garbage.nrrd");

  // Raw data cut short, and a header that claims far more voxels than the file holds.
  std::string header = nrrdHeader("short", "raw", "endian: little\n\n");
  writeFile(dir / "short.nrrd", concat(toBytes(header), Bytes(voxels.begin(), voxels.end() - 10)));
  expectLoadError([&] { loadNrrd(dir / "short.nrrd"); }, dir / "short.nrrd");
  std::string big = "NRRD0004\ntype: short\ndimension: 3\nsizes: 500 500 500\nencoding: raw\nendian: little\n\n";
  writeFile(dir / "big.nrrd", concat(toBytes(big), voxels));
  expectLoadError([&] { loadNrrd(dir / "big.nrrd"); }, dir / "big.nrrd", "truncated");

  // Truncated gzip stream.
  Bytes packed = deflateBytes(voxels, true);
  writeFile(dir / "cut.nrrd", concat(toBytes(nrrdHeader("short", "gzip", "endian: little\n\n")),
                                     Bytes(packed.begin(), packed.begin() + std::ptrdiff_t(packed.size() / 2))));
  expectLoadError([&] { loadNrrd(dir / "cut.nrrd"); }, dir / "cut.nrrd");

  std::string absurd = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 100000 100000 100000\nencoding: raw\n\n";
  writeFile(dir / "absurd.nrrd", concat(toBytes(absurd), voxels));
  expectLoadError([&] { loadNrrd(dir / "absurd.nrrd"); }, dir / "absurd.nrrd", "memory budget");

  std::string negative = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 5 -4 3\nencoding: raw\n\n";
  writeFile(dir / "negative.nrrd", concat(toBytes(negative), voxels));
  expectLoadError([&] { loadNrrd(dir / "negative.nrrd"); }, dir / "negative.nrrd");

  std::string flat = "NRRD0004\ntype: uchar\ndimension: 2\nsizes: 6 10\nencoding: raw\n\n";
  writeFile(dir / "flat.nrrd", concat(toBytes(flat), voxels));
  expectLoadError([&] { loadNrrd(dir / "flat.nrrd"); }, dir / "flat.nrrd", "3D");

  std::string rgb = "NRRD0004\ntype: uchar\ndimension: 3\nsizes: 3 5 4\nkinds: RGB-color domain domain\n"
                    "encoding: raw\n\n";
  writeFile(dir / "rgb.nrrd", concat(toBytes(rgb), voxels));
  expectLoadError([&] { loadNrrd(dir / "rgb.nrrd"); }, dir / "rgb.nrrd", "component");
  std::string series = "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 5 4 3 2\nencoding: raw\n\n";
  writeFile(dir / "series.nrrd", concat(toBytes(series), concat(voxels, voxels)));
  expectLoadError([&] { loadNrrd(dir / "series.nrrd"); }, dir / "series.nrrd");
  std::string vectors = "NRRD0004\ntype: uchar\ndimension: 4\nsizes: 2 5 4 3\nencoding: raw\nspace dimension: 3\n"
                        "space directions: none (1,0,0) (0,1,0) (0,0,1)\n\n";
  writeFile(dir / "vectors.nrrd", concat(toBytes(vectors), concat(voxels, voxels)));
  expectLoadError([&] { loadNrrd(dir / "vectors.nrrd"); }, dir / "vectors.nrrd", "component");

  std::string wide = "NRRD0004\ntype: int64\ndimension: 3\nsizes: 5 4 3\nencoding: raw\nendian: little\n\n";
  writeFile(dir / "wide.nrrd", concat(toBytes(wide), Bytes(kVoxels * 8, 0)));
  expectLoadError([&] { loadNrrd(dir / "wide.nrrd"); }, dir / "wide.nrrd", "int64");

  writeFile(dir / "lost.nhdr", nrrdHeader("uchar", "raw", "data file: missing.raw\n"));
  expectLoadError([&] { loadNrrd(dir / "lost.nhdr"); }, dir / "lost.nhdr");
}

// ---------------------------------------------------------------- NIfTI

// A NIfTI-1 single-file image of the test pattern.
struct NiftiOptions {
  short datatype = DT_INT16;
  short bitpix = 16;
  float pixdim[3] = {1, 1, 1};
  float slope = 0, inter = 0;
  short qformCode = 0, sformCode = 0;
  float srow[3][4] = {};
  short dims[8] = {3, 5, 4, 3, 1, 1, 1, 1};
};

Bytes niftiHeader(const NiftiOptions& o) {
  nifti_1_header h;
  std::memset(&h, 0, sizeof h);
  h.sizeof_hdr = 348;
  std::memcpy(h.dim, o.dims, sizeof h.dim);
  h.datatype = o.datatype;
  h.bitpix = o.bitpix;
  h.pixdim[0] = 1;
  for (int a = 0; a < 3; ++a) h.pixdim[a + 1] = o.pixdim[a];
  h.vox_offset = 352;
  h.scl_slope = o.slope;
  h.scl_inter = o.inter;
  h.qform_code = o.qformCode;
  h.sform_code = o.sformCode;
  std::memcpy(h.srow_x, o.srow[0], sizeof h.srow_x);
  std::memcpy(h.srow_y, o.srow[1], sizeof h.srow_y);
  std::memcpy(h.srow_z, o.srow[2], sizeof h.srow_z);
  std::memcpy(h.magic, "n+1", 4);
  Bytes out(352, 0);  // the header, then a zero 4-byte extension flag: no extensions
  std::memcpy(out.data(), &h, sizeof h);
  return out;
}

TEST(NiftiRoundTrip, PixdimOnlyInt16) {
  TempDir dir;
  NiftiOptions o;
  o.pixdim[0] = 0.5f;
  o.pixdim[1] = 0.75f;
  o.pixdim[2] = 2.0f;
  writeFile(dir / "v.nii", concat(niftiHeader(o), patternBytes<std::int16_t>(false, -30)));
  Volume v = loadNifti(dir / "v.nii");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {0.5, 0.75, 2.0});
  expectVec(v.origin, {0, 0, 0});
  expectDirection(v, glm::dmat3(1.0));
}

TEST(NiftiRoundTrip, SformWithRotationGivesSpacingDirectionOrigin) {
  TempDir dir;
  NiftiOptions o;
  o.sformCode = NIFTI_XFORM_SCANNER_ANAT;
  o.qformCode = 0;
  // Columns: i -> 2*(cos30, sin30, 0), j -> 3*(-sin30, cos30, 0), k -> 0.5*(0,0,1).
  const glm::dmat3 r = rotationZ(30.0);
  const double s[3] = {2.0, 3.0, 0.5};
  const double t[3] = {-10.0, 20.0, 5.5};
  for (int row = 0; row < 3; ++row) {
    for (int col = 0; col < 3; ++col) o.srow[row][col] = float(r[col][row] * s[col]);
    o.srow[row][3] = float(t[row]);
  }
  writeFile(dir / "v.nii", concat(niftiHeader(o), patternBytes<std::int16_t>(false)));
  Volume v = loadVolume(dir / "v.nii");
  expectPattern(v, ScalarType::i16);
  expectVec(v.spacing, {2.0, 3.0, 0.5}, 1e-6);
  expectVec(v.origin, {-10.0, 20.0, 5.5}, 1e-6);
  expectDirection(v, r, 1e-6);
}

TEST(NiftiRoundTrip, ScaleSlopeConvertsToFloat) {
  TempDir dir;
  NiftiOptions o;
  o.datatype = DT_UINT8;
  o.bitpix = 8;
  o.slope = 2.0f;
  o.inter = -5.0f;
  writeFile(dir / "v.nii", concat(niftiHeader(o), patternBytes<std::uint8_t>(false)));
  Volume v = loadNifti(dir / "v.nii");
  expectPattern(v, ScalarType::f32, 0.0, 2.0, -5.0);
  // Slope 1 / intercept 0 keeps the native type.
  o.slope = 1.0f;
  o.inter = 0.0f;
  writeFile(dir / "w.nii", concat(niftiHeader(o), patternBytes<std::uint8_t>(false)));
  expectPattern(loadNifti(dir / "w.nii"), ScalarType::u8);
  // The stored bytes and their float32 rescale are held at once: both count against the
  // memory budget (5 x 4 x 3 voxels: 60 + 240 bytes).
  setMemoryBudget(60 + 240 - 1);
  expectLoadError([&] { loadNifti(dir / "v.nii"); }, dir / "v.nii", "the stored voxels and their float32 rescale need");
  setMemoryBudget(60 + 240);
  expectPattern(loadNifti(dir / "v.nii"), ScalarType::f32, 0.0, 2.0, -5.0);
  setMemoryBudget(0);
}

TEST(NiftiRoundTrip, NanIsKeptAndSkippedByTheRange) {
  TempDir dir;
  NiftiOptions o;
  o.datatype = DT_FLOAT32;
  o.bitpix = 32;
  Bytes voxels = patternBytes<float>(false, 1.0);
  const float nan = std::numeric_limits<float>::quiet_NaN();
  std::memcpy(voxels.data() + 4 * 7, &nan, 4);  // the library's own reader would make this 0
  writeFile(dir / "v.nii", concat(niftiHeader(o), voxels));
  Volume v = loadNifti(dir / "v.nii");
  EXPECT_TRUE(std::isnan(v.voxels<float>()[7]));
  EXPECT_EQ(v.range, glm::dvec2(1.0, patternValue(kVoxels - 1, 1.0)));
}

TEST(NiftiRoundTrip, BigEndianHeaderAndVoxels) {
  TempDir dir;
  NiftiOptions o;
  o.pixdim[2] = 3.0f;
  Bytes header = niftiHeader(o);
  // Swap every field the header sets: sizeof_hdr, dim, datatype, bitpix, pixdim, vox_offset.
  auto swapAt = [&](std::size_t offset, std::size_t size, int count) {
    for (int n = 0; n < count; ++n)
      std::reverse(header.begin() + std::ptrdiff_t(offset + n * size), header.begin() + std::ptrdiff_t(offset + (n + 1) * size));
  };
  swapAt(offsetof(nifti_1_header, sizeof_hdr), 4, 1);
  swapAt(offsetof(nifti_1_header, dim), 2, 8);
  swapAt(offsetof(nifti_1_header, datatype), 2, 1);
  swapAt(offsetof(nifti_1_header, bitpix), 2, 1);
  swapAt(offsetof(nifti_1_header, pixdim), 4, 8);
  swapAt(offsetof(nifti_1_header, vox_offset), 4, 1);
  writeFile(dir / "v.nii", concat(header, patternBytes<std::int16_t>(true, -30)));
  Volume v = loadNifti(dir / "v.nii");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {1, 1, 3});
}

TEST(NiftiRoundTrip, GzippedFloat) {
  TempDir dir;
  NiftiOptions o;
  o.datatype = DT_FLOAT32;
  o.bitpix = 32;
  writeFile(dir / "v.nii.gz", deflateBytes(concat(niftiHeader(o), patternBytes<float>(false, 0.5)), true));
  expectPattern(loadVolume(dir / "v.nii.gz"), ScalarType::f32, 0.5);
}

TEST(NiftiRoundTrip, Nifti2Uint16WithQform) {
  TempDir dir;
  nifti_2_header h;
  std::memset(&h, 0, sizeof h);
  h.sizeof_hdr = 540;
  std::memcpy(h.magic, "n+2\0\r\n\032\n", 8);
  h.datatype = DT_UINT16;
  h.bitpix = 16;
  const std::int64_t dims[8] = {3, 5, 4, 3, 1, 1, 1, 1};
  std::memcpy(h.dim, dims, sizeof h.dim);
  h.pixdim[0] = -1;  // qfac -1: the k axis is flipped
  h.pixdim[1] = 1.25;
  h.pixdim[2] = 1.5;
  h.pixdim[3] = 2.0;
  h.vox_offset = 544;
  h.qform_code = NIFTI_XFORM_SCANNER_ANAT;
  h.qoffset_x = 1;
  h.qoffset_y = 2;
  h.qoffset_z = 3;
  Bytes bytes(544, 0);
  std::memcpy(bytes.data(), &h, sizeof h);
  writeFile(dir / "v.nii", concat(bytes, patternBytes<std::uint16_t>(false)));
  Volume v = loadNifti(dir / "v.nii");
  expectPattern(v, ScalarType::u16);
  expectVec(v.spacing, {1.25, 1.5, 2.0});
  expectVec(v.origin, {1, 2, 3});
  expectDirection(v, glm::dmat3(glm::dvec3(1, 0, 0), glm::dvec3(0, 1, 0), glm::dvec3(0, 0, -1)));
}

// A .nii.gz whose stream inflates to more than the header's voxels is refused (the plain
// .nii keeps accepting trailing bytes, as the other raw formats do); the exact size loads.
TEST(NiftiBadInput, GzipStreamLongerThanTheHeaderDeclaresIsRefused) {
  TempDir dir;
  NiftiOptions o;
  const Bytes voxels = patternBytes<std::int16_t>(false);
  writeFile(dir / "exact.nii.gz", deflateBytes(concat(niftiHeader(o), voxels), true));
  expectPattern(loadVolume(dir / "exact.nii.gz"), ScalarType::i16);
  writeFile(dir / "long.nii.gz", deflateBytes(concat(niftiHeader(o), concat(voxels, Bytes(1, 0))), true));
  expectLoadError([&] { loadNifti(dir / "long.nii.gz"); }, dir / "long.nii.gz", "holds more than the");
  writeFile(dir / "long.nii", concat(niftiHeader(o), concat(voxels, Bytes(16, 0))));
  expectPattern(loadVolume(dir / "long.nii"), ScalarType::i16);
}

TEST(NiftiBadInput, EachFailureIsOneLineNamingTheFile) {
  TempDir dir;
  NiftiOptions o;
  const Bytes voxels = patternBytes<std::int16_t>(false);
  expectLoadError([&] { loadNifti(dir / "none.nii"); }, dir / "none.nii", "no such file");

  writeFile(dir / "garbage.nii", Bytes(600, 0x41));
  expectLoadError([&] { loadNifti(dir / "garbage.nii"); }, dir / "garbage.nii", "NIfTI");

  writeFile(dir / "short.nii", concat(niftiHeader(o), Bytes(voxels.begin(), voxels.end() - 7)));
  expectLoadError([&] { loadNifti(dir / "short.nii"); }, dir / "short.nii", "truncated");

  Bytes cut = deflateBytes(concat(niftiHeader(o), voxels), true);
  cut.resize(cut.size() - 20);
  writeFile(dir / "cut.nii.gz", cut);
  expectLoadError([&] { loadNifti(dir / "cut.nii.gz"); }, dir / "cut.nii.gz");

  NiftiOptions big = o;
  big.dims[1] = big.dims[2] = big.dims[3] = 1000;  // claims 2 GB, file holds 120 bytes
  writeFile(dir / "big.nii", concat(niftiHeader(big), voxels));
  expectLoadError([&] { loadNifti(dir / "big.nii"); }, dir / "big.nii", "truncated");

  NiftiOptions absurd = o;
  absurd.dims[0] = 7;
  absurd.dims[1] = absurd.dims[2] = absurd.dims[3] = 32767;
  absurd.dims[5] = 1;
  writeFile(dir / "absurd.nii", concat(niftiHeader(absurd), voxels));
  expectLoadError([&] { loadNifti(dir / "absurd.nii"); }, dir / "absurd.nii");

  NiftiOptions negative = o;
  negative.dims[2] = -4;
  writeFile(dir / "negative.nii", concat(niftiHeader(negative), voxels));
  expectLoadError([&] { loadNifti(dir / "negative.nii"); }, dir / "negative.nii");

  NiftiOptions series = o;
  series.dims[0] = 4;
  series.dims[4] = 2;
  writeFile(dir / "series.nii", concat(niftiHeader(series), concat(voxels, voxels)));
  expectLoadError([&] { loadNifti(dir / "series.nii"); }, dir / "series.nii", "4D");

  NiftiOptions vector = o;
  vector.dims[0] = 5;
  vector.dims[5] = 3;
  writeFile(dir / "vector.nii", concat(niftiHeader(vector), concat(voxels, concat(voxels, voxels))));
  expectLoadError([&] { loadNifti(dir / "vector.nii"); }, dir / "vector.nii", "vector");

  NiftiOptions rgb = o;
  rgb.datatype = DT_RGB24;
  rgb.bitpix = 24;
  writeFile(dir / "rgb.nii", concat(niftiHeader(rgb), Bytes(kVoxels * 3, 0)));
  expectLoadError([&] { loadNifti(dir / "rgb.nii"); }, dir / "rgb.nii", "not supported");
}

// ---------------------------------------------------------------- MetaImage

std::string metaHeader(const std::string& type, const std::string& extra, const std::string& dataFile) {
  return "ObjectType = Image\nNDims = 3\nBinaryData = True\n" + extra + "DimSize = 5 4 3\nElementType = " + type +
         "\nElementDataFile = " + dataFile + "\n";
}

TEST(MetaRoundTrip, MhdWithRawFileAndTransformMatrix) {
  TempDir dir;
  // ITK order: numbers 0..2 are the i axis direction (here world +y), 3..5 j (world -x).
  writeFile(dir / "v.mhd", metaHeader("MET_SHORT",
                                      "BinaryDataByteOrderMSB = False\nTransformMatrix = 0 1 0 -1 0 0 0 0 1\n"
                                      "Offset = 1.5 -2 3\nElementSpacing = 0.5 0.25 4\n",
                                      "v.raw"));
  writeFile(dir / "v.raw", patternBytes<std::int16_t>(false, -30));
  Volume v = loadVolume(dir / "v.mhd");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {0.5, 0.25, 4});
  expectVec(v.origin, {1.5, -2, 3});
  expectDirection(v, glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1)));
}

TEST(MetaRoundTrip, MhaInlineBigEndian) {
  TempDir dir;
  std::string header = metaHeader("MET_FLOAT", "ElementByteOrderMSB = True\nOrigin = 0 0 -5\nElementSize = 2 2 2\n",
                                  "LOCAL");
  writeFile(dir / "v.mha", concat(toBytes(header), patternBytes<float>(true, 0.5)));
  Volume v = loadMetaImage(dir / "v.mha");
  expectPattern(v, ScalarType::f32, 0.5);
  expectVec(v.spacing, {2, 2, 2});  // ElementSize stands in for ElementSpacing
  expectVec(v.origin, {0, 0, -5});
}

TEST(MetaRoundTrip, MhaCompressedInline) {
  TempDir dir;
  Bytes packed = deflateBytes(patternBytes<std::uint16_t>(false), false);
  std::string header = metaHeader("MET_USHORT",
                                  "CompressedData = True\nCompressedDataSize = " + std::to_string(packed.size()) + "\n",
                                  "LOCAL");
  writeFile(dir / "v.mha", concat(toBytes(header), packed));
  expectPattern(loadVolume(dir / "v.mha"), ScalarType::u16);
}

TEST(MetaRoundTrip, HeaderSizeMinusOneSkipsToTheLastBytes) {
  TempDir dir;
  writeFile(dir / "v.mhd", metaHeader("MET_UCHAR", "HeaderSize = -1\n", "v.dat"));
  writeFile(dir / "v.dat", concat(Bytes(33, 0xff), patternBytes<std::uint8_t>(false)));
  expectPattern(loadMetaImage(dir / "v.mhd"), ScalarType::u8);
  writeFile(dir / "w.mhd", metaHeader("MET_UCHAR", "HeaderSize = 33\n", "v.dat"));
  expectPattern(loadMetaImage(dir / "w.mhd"), ScalarType::u8);
}

TEST(MetaBadInput, EachFailureIsOneLineNamingTheFile) {
  TempDir dir;
  const Bytes voxels = patternBytes<std::int16_t>(false);
  expectLoadError([&] { loadMetaImage(dir / "none.mha"); }, dir / "none.mha", "no such file");

  writeFile(dir / "garbage.mha", Bytes(4000, 0x01));
  expectLoadError([&] { loadMetaImage(dir / "garbage.mha"); }, dir / "garbage.mha", "MetaImage");

  writeFile(dir / "short.mha", concat(toBytes(metaHeader("MET_SHORT", "", "LOCAL")), Bytes(voxels.begin(), voxels.end() - 3)));
  expectLoadError([&] { loadMetaImage(dir / "short.mha"); }, dir / "short.mha", "truncated");

  writeFile(dir / "big.mha", concat(toBytes("NDims = 3\nDimSize = 500 500 500\nElementType = MET_SHORT\n"
                                            "ElementDataFile = LOCAL\n"),
                                    voxels));
  expectLoadError([&] { loadMetaImage(dir / "big.mha"); }, dir / "big.mha", "truncated");

  Bytes packed = deflateBytes(voxels, false);
  Bytes cut(packed.begin(), packed.begin() + std::ptrdiff_t(packed.size() / 2));
  writeFile(dir / "cut.mha", concat(toBytes(metaHeader("MET_SHORT", "CompressedData = True\n", "LOCAL")), cut));
  expectLoadError([&] { loadMetaImage(dir / "cut.mha"); }, dir / "cut.mha", "truncated");

  writeFile(dir / "absurd.mha",
            concat(toBytes("NDims = 3\nDimSize = 100000 100000 100000\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"),
                   voxels));
  expectLoadError([&] { loadMetaImage(dir / "absurd.mha"); }, dir / "absurd.mha", "memory budget");

  writeFile(dir / "negative.mha",
            concat(toBytes("NDims = 3\nDimSize = 5 -4 3\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"), voxels));
  expectLoadError([&] { loadMetaImage(dir / "negative.mha"); }, dir / "negative.mha", "positive");

  writeFile(dir / "type.mha", concat(toBytes(metaHeader("MET_LONG_LONG", "", "LOCAL")), Bytes(kVoxels * 8, 0)));
  expectLoadError([&] { loadMetaImage(dir / "type.mha"); }, dir / "type.mha", "MET_LONG_LONG");

  writeFile(dir / "rgb.mha",
            concat(toBytes(metaHeader("MET_UCHAR", "ElementNumberOfChannels = 3\n", "LOCAL")), Bytes(kVoxels * 3, 0)));
  expectLoadError([&] { loadMetaImage(dir / "rgb.mha"); }, dir / "rgb.mha", "channels");

  writeFile(dir / "list.mhd", metaHeader("MET_UCHAR", "", "LIST"));
  expectLoadError([&] { loadMetaImage(dir / "list.mhd"); }, dir / "list.mhd", "LIST");

  writeFile(dir / "lost.mhd", metaHeader("MET_UCHAR", "", "lost.raw"));
  expectLoadError([&] { loadMetaImage(dir / "lost.mhd"); }, dir / "lost.mhd", "lost.raw");

  writeFile(dir / "flat.mha", concat(toBytes("NDims = 2\nDimSize = 6 10\nElementType = MET_UCHAR\nElementDataFile = LOCAL\n"),
                                     voxels));
  expectLoadError([&] { loadMetaImage(dir / "flat.mha"); }, dir / "flat.mha", "2D");
}

// ---------------------------------------------------------------- legacy VTK

std::string vtkHeader(const std::string& encoding, const std::string& type, const std::string& dims = "5 4 3",
                      const std::string& count = "60") {
  return "# vtk DataFile Version 3.0\ntest volume\n" + encoding +
         "\nDATASET STRUCTURED_POINTS\nDIMENSIONS " + dims + "\nSPACING 0.5 1 2\nORIGIN -1 2 -3\nPOINT_DATA " + count +
         "\nSCALARS density " + type + " 1\nLOOKUP_TABLE default\n";
}

std::string asciiPattern(double bias) {
  std::string text;
  for (int n = 0; n < kVoxels; ++n) text += std::to_string(int(patternValue(n, bias))) + (n % 9 == 8 ? "\n" : " ");
  return text + "\n";
}

TEST(VtkLegacyRoundTrip, AsciiShort) {
  TempDir dir;
  writeFile(dir / "v.vtk", vtkHeader("ASCII", "short") + asciiPattern(-30));
  Volume v = loadVolume(dir / "v.vtk");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {0.5, 1, 2});
  expectVec(v.origin, {-1, 2, -3});
}

TEST(VtkLegacyRoundTrip, BinaryIsBigEndian) {
  TempDir dir;
  writeFile(dir / "f.vtk", concat(toBytes(vtkHeader("BINARY", "float")), patternBytes<float>(true, 0.5)));
  expectPattern(loadVtkLegacy(dir / "f.vtk"), ScalarType::f32, 0.5);
  writeFile(dir / "u.vtk", concat(toBytes(vtkHeader("BINARY", "unsigned_int")), patternBytes<std::uint32_t>(true)));
  expectPattern(loadVtkLegacy(dir / "u.vtk"), ScalarType::u32);
}

TEST(VtkLegacyRoundTrip, AspectRatioWithoutComponentCount) {
  TempDir dir;
  std::string text =
      "# vtk DataFile Version 2.0\nold style\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 5 4 3\n"
      "ASPECT_RATIO 3 3 1\nORIGIN 0 0 0\nPOINT_DATA 60\nSCALARS s unsigned_char\nLOOKUP_TABLE default\n" +
      asciiPattern(0);
  writeFile(dir / "v.vtk", text);
  Volume v = loadVtkLegacy(dir / "v.vtk");
  expectPattern(v, ScalarType::u8);
  expectVec(v.spacing, {3, 3, 1});
}

TEST(VtkLegacyBadInput, EachFailureIsOneLineNamingTheFile) {
  TempDir dir;
  expectLoadError([&] { loadVtkLegacy(dir / "none.vtk"); }, dir / "none.vtk", "no such file");

  writeFile(dir / "garbage.vtk", Bytes(300, 0x00));
  expectLoadError([&] { loadVtkLegacy(dir / "garbage.vtk"); }, dir / "garbage.vtk", "legacy VTK");

  std::string ascii = asciiPattern(0);
  writeFile(dir / "short.vtk", vtkHeader("ASCII", "short") + ascii.substr(0, ascii.size() / 2));
  expectLoadError([&] { loadVtkLegacy(dir / "short.vtk"); }, dir / "short.vtk", "truncated");

  Bytes binary = patternBytes<float>(true);
  writeFile(dir / "short_bin.vtk",
            concat(toBytes(vtkHeader("BINARY", "float")), Bytes(binary.begin(), binary.end() - 5)));
  expectLoadError([&] { loadVtkLegacy(dir / "short_bin.vtk"); }, dir / "short_bin.vtk", "truncated");

  writeFile(dir / "big.vtk", concat(toBytes(vtkHeader("BINARY", "float", "500 500 500", "125000000")), binary));
  expectLoadError([&] { loadVtkLegacy(dir / "big.vtk"); }, dir / "big.vtk", "truncated");

  writeFile(dir / "absurd.vtk", vtkHeader("ASCII", "float", "100000 100000 100000", "1000000000000000") + ascii);
  expectLoadError([&] { loadVtkLegacy(dir / "absurd.vtk"); }, dir / "absurd.vtk", "memory budget");

  writeFile(dir / "negative.vtk", vtkHeader("ASCII", "float", "5 -4 3", "-60") + ascii);
  expectLoadError([&] { loadVtkLegacy(dir / "negative.vtk"); }, dir / "negative.vtk", "positive");

  writeFile(dir / "mismatch.vtk", vtkHeader("ASCII", "float", "5 4 3", "61") + ascii);
  expectLoadError([&] { loadVtkLegacy(dir / "mismatch.vtk"); }, dir / "mismatch.vtk", "POINT_DATA");

  std::string vec = "# vtk DataFile Version 3.0\nv\nASCII\nDATASET STRUCTURED_POINTS\nDIMENSIONS 5 4 3\n"
                    "POINT_DATA 60\nSCALARS v float 3\nLOOKUP_TABLE default\n" + ascii;
  writeFile(dir / "vec.vtk", vec);
  expectLoadError([&] { loadVtkLegacy(dir / "vec.vtk"); }, dir / "vec.vtk", "components");

  writeFile(dir / "grid.vtk", "# vtk DataFile Version 3.0\ng\nASCII\nDATASET UNSTRUCTURED_GRID\nPOINTS 0 float\n");
  expectLoadError([&] { loadVtkLegacy(dir / "grid.vtk"); }, dir / "grid.vtk", "UNSTRUCTURED_GRID");

  writeFile(dir / "bit.vtk", vtkHeader("ASCII", "bit") + ascii);
  expectLoadError([&] { loadVtkLegacy(dir / "bit.vtk"); }, dir / "bit.vtk", "not supported");

  writeFile(dir / "range.vtk", vtkHeader("ASCII", "unsigned_char") + "300 " + ascii);
  expectLoadError([&] { loadVtkLegacy(dir / "range.vtk"); }, dir / "range.vtk", "not a valid unsigned_char");
}

// ---------------------------------------------------------------- vtk.js

void writeVtkJs(const fs::path& folder, const std::string& dataType, const std::string& encode,
                const std::string& extent, const std::string& extra, const Bytes& data, bool gzip,
                const std::string& size = "60") {
  fs::create_directories(folder / "data");
  writeFile(folder / "index.json",
            "{\"vtkClass\": \"vtkImageData\", \"spacing\": [0.5, 1, 2], \"origin\": [10, 20, 30], \"extent\": [" +
                extent + "], " + extra +
                "\"pointData\": {\"vtkClass\": \"vtkDataSetAttributes\", \"arrays\": [{\"data\": {"
                "\"numberOfComponents\": 1, \"name\": \"s\", \"vtkClass\": \"vtkDataArray\", \"dataType\": \"" +
                dataType + "\", \"ref\": {\"registration\": \"setScalars\", \"encode\": \"" + encode +
                "\", \"basepath\": \"data\", \"id\": \"abc\"}, \"size\": " + size + "}}]}}");
  writeFile(folder / "data" / (gzip ? "abc.gz" : "abc"), gzip ? deflateBytes(data, true) : data);
}

TEST(VtkJsRoundTrip, GzipLittleEndianWithDirection) {
  TempDir dir;
  writeVtkJs(dir / "v.vti", "Int16Array", "LittleEndian", "0, 4, 0, 3, 0, 2",
             "\"direction\": [0, 1, 0, -1, 0, 0, 0, 0, 1], ", patternBytes<std::int16_t>(false, -30), true);
  Volume v = loadVolume(dir / "v.vti");
  expectPattern(v, ScalarType::i16, -30);
  expectVec(v.spacing, {0.5, 1, 2});
  expectVec(v.origin, {10, 20, 30});
  expectDirection(v, glm::dmat3(glm::dvec3(0, 1, 0), glm::dvec3(-1, 0, 0), glm::dvec3(0, 0, 1)));
}

TEST(VtkJsRoundTrip, UncompressedBigEndianWithExtentOffset) {
  TempDir dir;
  writeVtkJs(dir / "v.vti", "Float32Array", "BigEndian", "2, 6, 0, 3, -1, 1", "", patternBytes<float>(true, 0.5),
             false);
  Volume v = loadVtkJs(dir / "v.vti");
  expectPattern(v, ScalarType::f32, 0.5);
  // Voxel (0,0,0) sits at extent index (2, 0, -1): origin + (2*0.5, 0, -1*2).
  expectVec(v.origin, {11, 20, 28});
}

TEST(VtkJsBadInput, EachFailureIsOneLineNamingTheFolder) {
  TempDir dir;
  expectLoadError([&] { loadVtkJs(dir / "none.vti"); }, dir / "none.vti", "no such file");

  fs::create_directories(dir / "garbage.vti");
  writeFile(dir / "garbage.vti/index.json", std::string("{ not json"));
  expectLoadError([&] { loadVtkJs(dir / "garbage.vti"); }, dir / "garbage.vti", "JSON");

  fs::create_directories(dir / "empty.vti");
  expectLoadError([&] { loadVtkJs(dir / "empty.vti"); }, dir / "empty.vti", "index.json");

  Bytes voxels = patternBytes<std::int16_t>(false);
  writeVtkJs(dir / "short.vti", "Int16Array", "LittleEndian", "0, 4, 0, 3, 0, 2", "",
             Bytes(voxels.begin(), voxels.end() - 2), true);
  expectLoadError([&] { loadVtkJs(dir / "short.vti"); }, dir / "short.vti", "truncated");

  writeVtkJs(dir / "short_raw.vti", "Int16Array", "LittleEndian", "0, 4, 0, 3, 0, 2", "",
             Bytes(voxels.begin(), voxels.end() - 2), false);
  expectLoadError([&] { loadVtkJs(dir / "short_raw.vti"); }, dir / "short_raw.vti", "truncated");

  writeVtkJs(dir / "big.vti", "Int16Array", "LittleEndian", "0, 499, 0, 499, 0, 499", "", voxels, true,
             "125000000");
  expectLoadError([&] { loadVtkJs(dir / "big.vti"); }, dir / "big.vti", "truncated");

  writeVtkJs(dir / "absurd.vti", "Int16Array", "LittleEndian", "0, 99999, 0, 99999, 0, 99999", "", voxels, true,
             "1e15");
  expectLoadError([&] { loadVtkJs(dir / "absurd.vti"); }, dir / "absurd.vti", "memory budget");

  writeVtkJs(dir / "negative.vti", "Int16Array", "LittleEndian", "0, 4, 3, 0, 0, 2", "", voxels, true);
  expectLoadError([&] { loadVtkJs(dir / "negative.vti"); }, dir / "negative.vti", "positive");

  writeVtkJs(dir / "type.vti", "BigInt64Array", "LittleEndian", "0, 4, 0, 3, 0, 2", "", voxels, true);
  expectLoadError([&] { loadVtkJs(dir / "type.vti"); }, dir / "type.vti", "BigInt64Array");

  writeVtkJs(dir / "rgb.vti", "Uint8Array", "LittleEndian", "0, 4, 0, 3, 0, 2", "", Bytes(180, 0), true, "180");
  std::string index;
  {
    std::ifstream in(dir / "rgb.vti/index.json");
    index.assign(std::istreambuf_iterator<char>(in), {});
  }
  index.replace(index.find("\"numberOfComponents\": 1"), 23, "\"numberOfComponents\": 3");
  writeFile(dir / "rgb.vti/index.json", index);
  expectLoadError([&] { loadVtkJs(dir / "rgb.vti"); }, dir / "rgb.vti", "components");

  fs::create_directories(dir / "nodata.vti");
  writeFile(dir / "nodata.vti/index.json", std::string("{\"extent\": [0,4,0,3,0,2], \"pointData\": {\"arrays\": "
                                                       "[{\"data\": {\"dataType\": \"Uint8Array\", \"ref\": {\"id\": \"zz\"}}}]}}"));
  expectLoadError([&] { loadVtkJs(dir / "nodata.vti"); }, dir / "nodata.vti", "missing");

  fs::create_directories(dir / "odd.vti");
  writeFile(dir / "odd.vti/index.json", std::string("{\"extent\": \"wide\"}"));
  expectLoadError([&] { loadVtkJs(dir / "odd.vti"); }, dir / "odd.vti", "extent");
}

// ---------------------------------------------------------------- bundled sample

TEST(SampleData, LidcNrrdLoads) {
  const fs::path sample = fs::path(VOXRAY_SOURCE_DIR) / "data/lidc2-chest-ct.nrrd";
  ASSERT_TRUE(fs::exists(sample)) << "run scripts/make-sample to create " << sample;
  Volume v = loadVolume(sample);
  expectLidcChestGeometry(v);
}

TEST(SampleData, LidcNrrdMatchesTheVtkJsOriginal) {
  SKIP_WITHOUT_SHARED_DATA();
  Volume nrrd = loadNrrd(fs::path(VOXRAY_SOURCE_DIR) / "data/lidc2-chest-ct.nrrd");
  Volume original = loadVtkJs(kSharedData / "lidc2-chest-ct/LIDC2.vti");
  EXPECT_EQ(nrrd.dims, original.dims);
  EXPECT_EQ(nrrd.type, original.type);
  expectVec(nrrd.spacing, original.spacing);
  expectVec(nrrd.origin, original.origin);
  EXPECT_TRUE(nrrd.data == original.data) << "voxel values differ";
}

}  // namespace
