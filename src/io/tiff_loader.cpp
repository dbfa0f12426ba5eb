// TIFF stacks (.tif, .tiff, .ome.tif, .ome.tiff): libtiff decodes the pages (strips or
// tiles, any compression it was built with); each page of the main directory chain is one
// z slice. Physical sizes come from the OME-XML in the first page's ImageDescription
// (parsed with pugixml), else from an ImageJ description and the resolution tags.
// libtiff's messages go to a per-file handler, never to stderr, and become one-line errors.
#include <tiffio.h>

#include <pugixml.hpp>

#include <cmath>
#include <cstdarg>
#include <cstdio>
#include <cstring>
#include <map>
#include <memory>
#include <optional>
#include <sstream>
#include <string>

#include "core/error.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

// The first libtiff error of one open file; warnings (unknown tags, ...) are dropped.
struct TiffMessages {
  std::string error;
};

int keepFirstError(TIFF*, void* user, const char* module, const char* format, va_list args) {
  auto* messages = static_cast<TiffMessages*>(user);
  if (messages->error.empty()) {
    char text[512];
    std::vsnprintf(text, sizeof text, format, args);
    messages->error = io::oneLine(module && *module ? std::string(module) + ": " + text : std::string(text));
  }
  return 1;  // handled: libtiff's default handler (stderr) stays silent
}

int dropWarning(TIFF*, void*, const char*, const char*, va_list) { return 1; }

struct TiffCloser {
  void operator()(TIFF* tif) const { TIFFClose(tif); }
};

// An open TIFF with its message sink; fail() turns the pending libtiff error into voxray's.
class TiffFile {
 public:
  explicit TiffFile(const std::string& file) : file_(file) {
    std::unique_ptr<TIFFOpenOptions, void (*)(TIFFOpenOptions*)> options(TIFFOpenOptionsAlloc(), TIFFOpenOptionsFree);
    TIFFOpenOptionsSetErrorHandlerExtR(options.get(), keepFirstError, &messages_);
    TIFFOpenOptionsSetWarningHandlerExtR(options.get(), dropWarning, nullptr);
    tif_.reset(TIFFOpenExt(file.c_str(), "r", options.get()));
    if (!tif_) throw fail("not a readable TIFF file (truncated, or not a TIFF?)");
  }
  TIFF* get() const { return tif_.get(); }
  // "what (libtiff: message)", or just "what" when libtiff said nothing.
  Error fail(const std::string& what) const {
    std::string said = messages_.error;
    if (said.rfind(file_ + ": ", 0) == 0) said.erase(0, file_.size() + 2);  // the path is said once, in front
    return fileError(file_, said.empty() ? what : what + " (libtiff: " + said + ")");
  }
  bool hasError() const { return !messages_.error.empty(); }
  const std::string& path() const { return file_; }

 private:
  std::string file_;
  TiffMessages messages_;
  std::unique_ptr<TIFF, TiffCloser> tif_;
};

template <typename T>
T tagOr(TIFF* tif, ttag_t tag, T fallback) {
  T value{};
  return TIFFGetField(tif, tag, &value) == 1 ? value : fallback;
}

std::string description(TIFF* tif) {
  const char* text = nullptr;
  return TIFFGetField(tif, TIFFTAG_IMAGEDESCRIPTION, &text) == 1 && text ? std::string(text) : std::string();
}

// The layout every page must share.
struct PageFormat {
  std::uint32_t width = 0, height = 0;
  ScalarType type = ScalarType::u8;
  bool operator==(const PageFormat&) const = default;
};

std::string describe(const PageFormat& f) {
  return std::to_string(f.width) + " x " + std::to_string(f.height) + " " + scalarTypeName(f.type);
}

// Reads and checks the current page's tags; `page` is 1-based, for messages.
PageFormat pageFormat(const TiffFile& file, int page) {
  TIFF* tif = file.get();
  const std::string& path = file.path();
  const std::string where = "page " + std::to_string(page) + ": ";
  PageFormat f;
  if (TIFFGetField(tif, TIFFTAG_IMAGEWIDTH, &f.width) != 1 || TIFFGetField(tif, TIFFTAG_IMAGELENGTH, &f.height) != 1)
    throw file.fail(where + "has no image width or length");
  const auto samples = tagOr<std::uint16_t>(tif, TIFFTAG_SAMPLESPERPIXEL, 1);
  const auto photometric = tagOr<std::uint16_t>(tif, TIFFTAG_PHOTOMETRIC, PHOTOMETRIC_MINISBLACK);
  if (samples != 1 || photometric == PHOTOMETRIC_RGB || photometric == PHOTOMETRIC_YCBCR)
    throw fileError(path, where + "has " + std::to_string(samples) +
                              " samples per pixel (RGB or multi-channel); only single-channel (greyscale) stacks "
                              "are supported, split the channels first");
  if (photometric == PHOTOMETRIC_PALETTE)
    throw fileError(path, where + "is a palette (indexed colour) image; only greyscale stacks are supported");
  const auto bits = tagOr<std::uint16_t>(tif, TIFFTAG_BITSPERSAMPLE, 1);
  const auto format = tagOr<std::uint16_t>(tif, TIFFTAG_SAMPLEFORMAT, SAMPLEFORMAT_UINT);
  std::optional<ScalarType> type;
  if (format == SAMPLEFORMAT_UINT || format == SAMPLEFORMAT_VOID) {
    type = bits == 8 ? ScalarType::u8 : bits == 16 ? ScalarType::u16 : bits == 32 ? ScalarType::u32 : type;
  } else if (format == SAMPLEFORMAT_INT) {
    type = bits == 8 ? ScalarType::i8 : bits == 16 ? ScalarType::i16 : bits == 32 ? ScalarType::i32 : type;
  } else if (format == SAMPLEFORMAT_IEEEFP) {
    type = bits == 32 ? ScalarType::f32 : bits == 64 ? ScalarType::f64 : type;
  }
  if (!type)
    throw fileError(path, where + "has " + std::to_string(bits) + "-bit samples of sample format " +
                              std::to_string(format) +
                              "; supported: 8/16/32-bit unsigned or signed integers, 32/64-bit floats");
  f.type = *type;
  return f;
}

// The most bytes one stored byte can decode to under `compression`, so that a header declaring
// more than the file could ever hold is refused before the volume is allocated (a 388-byte
// fuzz input declared a 67 108 864 x 4 float page and cost a 1 GB allocation).
// PackBits: a 2-byte run gives at most 128 bytes. Deflate: zlib's limit, ~1032. LZW: each code
// of 9 or more bits gives at most 4096 bytes. Other codecs (JPEG, ZSTD, LZMA, WebP...) have no
// small bound: 65536 lets any real file through and still stops a tiny file claiming gigabytes.
double maxExpansion(std::uint16_t compression) {
  switch (compression) {
    case COMPRESSION_NONE: return 1.0;
    case COMPRESSION_PACKBITS: return 64.0;
    case COMPRESSION_ADOBE_DEFLATE: case COMPRESSION_DEFLATE: return 1032.0;
    case COMPRESSION_LZW: return 4096.0 * 8.0 / 9.0;
    default: return 65536.0;
  }
}

// Refuses `what` (a page or a tile) of `bytes` decoded bytes when the file's `fileBytes` cannot
// hold it under the current page's compression.
void requireDecodable(const TiffFile& file, const std::string& what, std::uint64_t bytes, std::uint64_t fileBytes) {
  const auto compression = tagOr<std::uint16_t>(file.get(), TIFFTAG_COMPRESSION, COMPRESSION_NONE);
  if (double(bytes) > double(fileBytes) * maxExpansion(compression))
    throw fileError(file.path(), what + " (" + std::to_string(bytes) + " bytes), more than the file's " +
                                     std::to_string(fileBytes) + " bytes can hold with compression " +
                                     std::to_string(compression) + " (truncated or corrupt?)");
}

// Decodes the current page into `slice` (width * height voxels of `bytesPerVoxel`).
void readPage(const TiffFile& file, const PageFormat& f, int page, std::uint64_t fileBytes, std::byte* slice) {
  TIFF* tif = file.get();
  const std::size_t voxel = scalarTypeSize(f.type);
  const std::size_t rowBytes = std::size_t(f.width) * voxel;
  const std::string where = "page " + std::to_string(page) + ": ";
  if (TIFFIsTiled(tif)) {
    std::uint32_t tileW = 0, tileH = 0;
    TIFFGetField(tif, TIFFTAG_TILEWIDTH, &tileW);
    TIFFGetField(tif, TIFFTAG_TILELENGTH, &tileH);
    io::checkedVolumeBytes(file.path(), {tileW, tileH, 1}, f.type);  // a corrupt tile size is not allocated
    requireDecodable(file, where + "declares " + std::to_string(tileW) + " x " + std::to_string(tileH) + " tiles",
                     std::uint64_t(tileW) * tileH * voxel, fileBytes);
    const tmsize_t tileBytes = TIFFTileSize(tif);
    if (tileW == 0 || tileH == 0 || tileBytes < tmsize_t(std::size_t(tileW) * tileH * voxel))
      throw file.fail(where + "has a bad tile size");
    std::vector<std::byte> tile(static_cast<std::size_t>(tileBytes));
    for (std::uint32_t y = 0; y < f.height; y += tileH)
      for (std::uint32_t x = 0; x < f.width; x += tileW) {
        if (TIFFReadEncodedTile(tif, TIFFComputeTile(tif, x, y, 0, 0), tile.data(), tileBytes) < 0)
          throw file.fail(where + "cannot decode the tile at x " + std::to_string(x) + ", y " + std::to_string(y));
        // Edge tiles are padded to the full tile size: copy only what lies in the image.
        const std::size_t copyBytes = std::size_t(std::min(tileW, f.width - x)) * voxel;
        for (std::uint32_t row = 0; row < tileH && y + row < f.height; ++row)
          std::memcpy(slice + (std::size_t(y) + row) * rowBytes + std::size_t(x) * voxel,
                      tile.data() + std::size_t(row) * tileW * voxel, copyBytes);
      }
    return;
  }
  const auto rowsPerStrip = std::min(tagOr<std::uint32_t>(tif, TIFFTAG_ROWSPERSTRIP, f.height), f.height);
  const tmsize_t stripBytes = TIFFStripSize(tif);
  if (rowsPerStrip == 0 || stripBytes < tmsize_t(rowsPerStrip * rowBytes))
    throw file.fail(where + "has a bad strip size");
  std::vector<std::byte> strip(static_cast<std::size_t>(stripBytes));
  for (std::uint32_t y = 0; y < f.height; y += rowsPerStrip) {
    const std::uint32_t rows = std::min(rowsPerStrip, f.height - y);
    if (TIFFReadEncodedStrip(tif, TIFFComputeStrip(tif, y, 0), strip.data(), tmsize_t(rows * rowBytes)) <
        tmsize_t(rows * rowBytes))
      throw file.fail(where + "cannot decode the strip at row " + std::to_string(y) + " (truncated or corrupt?)");
    std::memcpy(slice + std::size_t(y) * rowBytes, strip.data(), rows * rowBytes);
  }
}

// Millimetres per unit of a length unit name (OME UnitsLength, ImageJ's units, TIFF's
// resolution units); nullopt for anything that is not a length.
std::optional<double> millimetresPer(std::string unit) {
  unit = io::toLower(unit);
  static const std::map<std::string, double> kUnits = {
      {"m", 1e3},       {"cm", 10.0},       {"mm", 1.0},          {"\xc2\xb5m", 1e-3},  // µm (UTF-8)
      {"um", 1e-3},     {"micron", 1e-3},   {"microns", 1e-3},    {"\\u00b5m", 1e-3},   // ImageJ's escape
      {"nm", 1e-6},     {"pm", 1e-9},       {"\xc3\x85", 1e-7},   {"\xe2\x84\xab", 1e-7},  // Å (two code points)
      {"angstrom", 1e-7}, {"in", 25.4},     {"inch", 25.4},       {"km", 1e6}};
  auto it = kUnits.find(unit);
  return it == kUnits.end() ? std::nullopt : std::optional<double>(it->second);
}

// Physical sizes found in the file, in millimetres; an axis left empty was not given.
struct PhysicalSizes {
  std::optional<double> x, y, z;
};

double positiveNumber(const std::string& path, const std::string& name, const std::string& text) {
  char* end = nullptr;
  const double value = std::strtod(text.c_str(), &end);
  if (text.empty() || *end != '\0' || !std::isfinite(value) || value <= 0.0)
    throw fileError(path, name + " '" + text + "' is not a positive number");
  return value;
}

double toMillimetres(const std::string& path, const std::string& name, double value, const std::string& unit) {
  const auto scale = millimetresPer(unit);
  if (!scale)
    throw fileError(path, name + " unit '" + unit + "' is not a length unit voxray knows (m, cm, mm, µm, nm, Å, inch)");
  return value * *scale;
}

// OME-XML: one 3D image, SizeC = SizeT = 1, and as many pages as SizeZ.
PhysicalSizes omeSizes(const std::string& path, const std::string& xml, std::uint32_t width, std::uint32_t height,
                       int pages) {
  pugi::xml_document doc;
  if (pugi::xml_parse_result parsed = doc.load_string(xml.c_str()); !parsed)
    throw fileError(path, std::string("the OME-XML in ImageDescription does not parse: ") + parsed.description() +
                              " at byte " + std::to_string(parsed.offset));
  // Element names may carry a namespace prefix (ome:Pixels): match the local name.
  auto localName = [](const char* name) {
    const char* colon = std::strrchr(name, ':');
    return colon ? colon + 1 : name;
  };
  pugi::xml_node pixels = doc.find_node([&](pugi::xml_node n) { return std::strcmp(localName(n.name()), "Pixels") == 0; });
  if (!pixels) throw fileError(path, "the OME-XML in ImageDescription has no Pixels element");
  int images = 0;
  doc.find_node([&](pugi::xml_node n) { images += std::strcmp(localName(n.name()), "Image") == 0; return false; });
  if (images > 1)
    throw fileError(path, "the OME-XML describes " + std::to_string(images) +
                              " images (series); only single-image OME-TIFF files are supported");
  auto size = [&](const char* name) { return pixels.attribute(name).as_llong(1); };
  if (size("SizeC") > 1)
    throw fileError(path, "OME-TIFF has SizeC = " + std::to_string(size("SizeC")) +
                              " channels; only single-channel stacks are supported, extract one channel first");
  if (size("SizeT") > 1)
    throw fileError(path, "OME-TIFF has SizeT = " + std::to_string(size("SizeT")) +
                              " time points; only single 3D stacks are supported, extract one time point first");
  if (size("SizeX") != (long long)width || size("SizeY") != (long long)height)
    throw fileError(path, "the OME-XML says SizeX x SizeY = " + std::to_string(size("SizeX")) + " x " +
                              std::to_string(size("SizeY")) + " but the pages are " + std::to_string(width) + " x " +
                              std::to_string(height));
  if (size("SizeZ") != pages)
    throw fileError(path, "the OME-XML says SizeZ = " + std::to_string(size("SizeZ")) + " but the file holds " +
                              std::to_string(pages) + " pages (OME datasets split over several files are not supported)");
  PhysicalSizes sizes;
  std::optional<double>* axes[3] = {&sizes.x, &sizes.y, &sizes.z};
  const char* names[3] = {"PhysicalSizeX", "PhysicalSizeY", "PhysicalSizeZ"};
  for (int a = 0; a < 3; ++a) {
    pugi::xml_attribute value = pixels.attribute(names[a]);
    if (!value) continue;
    pugi::xml_attribute unitAttribute = pixels.attribute((std::string(names[a]) + "Unit").c_str());
    const std::string unit = unitAttribute ? unitAttribute.value() : "\xc2\xb5m";  // OME's default unit is µm
    if (unit == "pixel" || unit == "reference frame") continue;  // uncalibrated: as if not given
    *axes[a] = toMillimetres(path, names[a], positiveNumber(path, names[a], value.value()), unit);
  }
  return sizes;
}

// ImageJ's "ImageJ=1.x\nimages=..\nslices=..\nspacing=..\nunit=micron\n" description.
std::map<std::string, std::string> imageJFields(const std::string& text) {
  std::map<std::string, std::string> fields;
  std::istringstream lines(text);
  for (std::string line; std::getline(lines, line);) {
    if (!line.empty() && line.back() == '\r') line.pop_back();
    if (auto eq = line.find('='); eq != std::string::npos) fields[line.substr(0, eq)] = line.substr(eq + 1);
  }
  return fields;
}

// Plain TIFF: XResolution / YResolution in pixels per ResolutionUnit (ImageJ: per its
// `unit`), and ImageJ's `spacing` for z.
PhysicalSizes resolutionSizes(const std::string& path, TIFF* tif, const std::string& text) {
  PhysicalSizes sizes;
  const bool imageJ = text.rfind("ImageJ=", 0) == 0;
  const auto fields = imageJ ? imageJFields(text) : std::map<std::string, std::string>{};
  auto field = [&](const char* key) {
    auto it = fields.find(key);
    return it == fields.end() ? std::string() : it->second;
  };
  for (const char* key : {"channels", "frames"})
    if (!field(key).empty() && std::atoi(field(key).c_str()) > 1)
      throw fileError(path, "ImageJ hyperstack with " + field(key) + " " + key +
                                "; only single-channel 3D stacks are supported, split the hyperstack first");
  std::string unit;
  switch (tagOr<std::uint16_t>(tif, TIFFTAG_RESOLUTIONUNIT, RESUNIT_INCH)) {
    case RESUNIT_INCH: unit = "inch"; break;
    case RESUNIT_CENTIMETER: unit = "cm"; break;
    default: break;  // RESUNIT_NONE: only an aspect ratio, unless ImageJ names the unit
  }
  if (!field("unit").empty()) unit = field("unit");  // ImageJ writes ResolutionUnit NONE and names the unit here
  if (!unit.empty() && millimetresPer(unit)) {
    const double mm = *millimetresPer(unit);
    std::optional<double>* axes[2] = {&sizes.x, &sizes.y};
    const ttag_t tags[2] = {TIFFTAG_XRESOLUTION, TIFFTAG_YRESOLUTION};
    for (int a = 0; a < 2; ++a) {
      float perUnit = 0.0f;
      if (TIFFGetField(tif, tags[a], &perUnit) == 1 && std::isfinite(perUnit) && perUnit > 0.0f)
        *axes[a] = mm / double(perUnit);
    }
    if (!field("spacing").empty()) sizes.z = positiveNumber(path, "ImageJ spacing", field("spacing")) * mm;
  }
  return sizes;
}

}  // namespace

Volume loadTiff(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::uint64_t fileBytes = io::fileSize(path);  // "no such file" / "is not a regular file" first
  TiffFile tiff(file);
  TIFF* tif = tiff.get();

  const int pages = int(TIFFNumberOfDirectories(tif));
  if (tiff.hasError() || pages < 1) throw tiff.fail("cannot read the list of pages (truncated or corrupt?)");
  const PageFormat format = pageFormat(tiff, 1);
  const std::string text = description(tif);

  Volume volume;
  volume.dims = {format.width, format.height, pages};
  volume.type = format.type;
  const std::size_t bytes = io::checkedVolumeBytes(file, volume.dims, format.type);
  const std::size_t sliceBytes = bytes / std::size_t(pages);
  requireDecodable(tiff, "page 1 declares " + describe(format), sliceBytes, fileBytes);

  const bool ome = text.find("<OME") != std::string::npos;
  const PhysicalSizes sizes =
      ome ? omeSizes(file, text, format.width, format.height, pages) : resolutionSizes(file, tif, text);
  // No z size: cubic voxels (the x size), or 1 when nothing is known.
  const double x = sizes.x.value_or(1.0);
  volume.spacing = glm::dvec3(x, sizes.y.value_or(x), sizes.z.value_or(x));

  volume.data.resize(bytes);
  for (int page = 1; page <= pages; ++page) {
    if (page > 1) {
      if (TIFFReadDirectory(tif) != 1) throw tiff.fail("cannot read page " + std::to_string(page) + " (truncated?)");
      const PageFormat other = pageFormat(tiff, page);
      if (!(other == format))
        throw fileError(file, "page " + std::to_string(page) + " is " + describe(other) + " but page 1 is " +
                                  describe(format) + "; every page of a stack must share size and type");
    }
    readPage(tiff, format, page, fileBytes, volume.data.data() + std::size_t(page - 1) * sliceBytes);
  }
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
