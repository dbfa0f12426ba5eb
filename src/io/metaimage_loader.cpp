// MetaImage (.mhd header + data file, .mha with the data inline after the header).
//
// The header is parsed by hand: Debian packages MetaIO only inside ITK (insighttoolkit),
// a large dependency for a "Key = Value" text header.
//
// Geometry follows ITK's MetaImageIO: TransformMatrix (or Rotation / Orientation) holds 9
// numbers in which numbers 0..2 are the world direction of the i axis, 3..5 of j, 6..8 of
// k (ITK writes matrix[axis * 3 + component] = GetDirection(axis)[component]). The
// world frame (LPS for ITK) is kept as written. HeaderSize applies to a separate data file
// (bytes to skip; -1 means "the voxels are the last bytes of the file") and -1 also to LOCAL.
#include <charconv>
#include <cmath>
#include <map>
#include <sstream>

#include "core/error.h"
#include "io/compression.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

// A header must reach its ElementDataFile line within this many bytes.
constexpr std::size_t kMaxHeaderBytes = std::size_t(1) << 20;

struct MetaHeader {
  std::map<std::string, std::string> fields;  // keys lower-cased
  std::uint64_t dataStart = 0;                // byte after the ElementDataFile line
};

std::string trim(const std::string& text) {
  std::size_t b = text.find_first_not_of(" \t\r\n");
  if (b == std::string::npos) return "";
  std::size_t e = text.find_last_not_of(" \t\r\n");
  return text.substr(b, e - b + 1);
}

MetaHeader parseHeader(const std::string& file, const std::vector<std::byte>& head) {
  MetaHeader header;
  const char* text = reinterpret_cast<const char*>(head.data());
  std::size_t pos = 0;
  while (pos < head.size()) {
    std::size_t end = pos;
    while (end < head.size() && text[end] != '\n') ++end;
    std::string line(text + pos, end - pos);
    pos = end < head.size() ? end + 1 : end;
    if (trim(line).empty()) continue;
    std::size_t eq = line.find('=');
    if (eq == std::string::npos)
      throw fileError(file, "not a MetaImage header: expected \"Key = Value\" lines (such as NDims = 3) before "
                            "ElementDataFile");
    std::string key = io::toLower(trim(line.substr(0, eq)));
    std::string value = trim(line.substr(eq + 1));
    if (key.empty() || key.size() > 64)
      throw fileError(file, "not a MetaImage header (bad key)");
    header.fields[key] = value;
    if (key == "elementdatafile") {  // always the last key; the data may follow directly
      header.dataStart = pos;
      return header;
    }
  }
  throw fileError(file, "not a MetaImage header: no ElementDataFile line" +
                            std::string(head.size() >= kMaxHeaderBytes ? " in the first 1 MiB" : ""));
}

const std::string* field(const MetaHeader& header, std::initializer_list<const char*> keys) {
  for (const char* key : keys) {
    auto it = header.fields.find(key);
    if (it != header.fields.end()) return &it->second;
  }
  return nullptr;
}

std::vector<double> parseNumbers(const std::string& file, const std::string& key, const std::string& value,
                                 std::size_t count) {
  std::vector<double> numbers;
  std::istringstream in(value);
  std::string token;
  while (in >> token) {
    double number = 0;
    auto [ptr, ec] = std::from_chars(token.data(), token.data() + token.size(), number);
    if (ec != std::errc() || ptr != token.data() + token.size() || !std::isfinite(number))
      throw fileError(file, key + " has a value that is not a finite number: \"" + io::oneLine(token) + "\"");
    numbers.push_back(number);
  }
  if (numbers.size() < count)
    throw fileError(file, key + " needs " + std::to_string(count) + " numbers, found " +
                              std::to_string(numbers.size()));
  return numbers;
}

// A header number that must be a whole number in [lo, hi], checked before it is converted
// (converting a double outside the integer's range is undefined behaviour).
std::int64_t wholeNumber(const std::string& file, const std::string& key, double value, double lo, double hi) {
  if (!(value >= lo && value <= hi) || value != std::floor(value))
    throw fileError(file, key + " must be a whole number from " + std::to_string(std::int64_t(lo)) + " to " +
                              std::to_string(std::int64_t(hi)) + ", not " + std::to_string(value));
  return std::int64_t(value);
}

bool parseBool(const std::string& value) {
  std::string v = io::toLower(value);
  return v == "true" || v == "1" || v == "yes";
}

std::optional<ScalarType> scalarTypeOfMet(const std::string& name) {
  static const std::map<std::string, ScalarType> kTypes = {
      {"MET_UCHAR", ScalarType::u8},  {"MET_CHAR", ScalarType::i8},  {"MET_USHORT", ScalarType::u16},
      {"MET_SHORT", ScalarType::i16}, {"MET_UINT", ScalarType::u32}, {"MET_INT", ScalarType::i32},
      {"MET_FLOAT", ScalarType::f32}, {"MET_DOUBLE", ScalarType::f64},
  };
  auto it = kTypes.find(name);
  if (it == kTypes.end()) return std::nullopt;
  return it->second;
}

}  // namespace

Volume loadMetaImage(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::uint64_t fileBytes = io::fileSize(path);
  const MetaHeader header =
      parseHeader(file, io::readFileRange(path, 0, std::size_t(std::min<std::uint64_t>(fileBytes, kMaxHeaderBytes))));
  auto required = [&](const char* key, const char* shown) -> const std::string& {
    const std::string* value = field(header, {key});
    if (!value) throw fileError(file, std::string("MetaImage header has no ") + shown + " line");
    return *value;
  };

  if (const std::string* objectType = field(header, {"objecttype"}); objectType && io::toLower(*objectType) != "image")
    throw fileError(file, "MetaImage ObjectType is \"" + io::oneLine(*objectType) + "\", expected Image");
  const std::vector<double> ndimsValue = parseNumbers(file, "NDims", required("ndims", "NDims"), 1);
  const int ndims = int(wholeNumber(file, "NDims", ndimsValue[0], 1, 16));
  const std::vector<double> dimSize = parseNumbers(file, "DimSize", required("dimsize", "DimSize"), std::size_t(ndims));
  if (ndims < 3) throw fileError(file, "is a " + std::to_string(ndims) + "D image; voxray renders 3D volumes");
  for (int a = 3; a < ndims; ++a)
    if (dimSize[a] != 1)
      throw fileError(file, "is " + std::to_string(ndims) + "D (DimSize " + std::to_string(a) + " is " +
                                std::to_string(dimSize[a]) + "); only 3D volumes are supported");
  std::array<std::int64_t, 3> dims{};
  for (int a = 0; a < 3; ++a) {
    if (dimSize[a] != std::floor(dimSize[a]) || std::abs(dimSize[a]) > 9.0e15)
      throw fileError(file, "DimSize must hold whole numbers");
    dims[a] = std::int64_t(dimSize[a]);
  }

  const std::string& typeName = required("elementtype", "ElementType");
  const auto type = scalarTypeOfMet(typeName);
  if (!type)
    throw fileError(file, "ElementType " + io::oneLine(typeName) +
                              " is not supported (use MET_UCHAR, MET_CHAR, MET_USHORT, MET_SHORT, MET_UINT, "
                              "MET_INT, MET_FLOAT or MET_DOUBLE)");
  if (const std::string* channels = field(header, {"elementnumberofchannels"}))
    if (parseNumbers(file, "ElementNumberOfChannels", *channels, 1)[0] != 1)
      throw fileError(file, "has " + io::oneLine(*channels) +
                                " channels per voxel; only scalar volumes are supported, extract one channel first");
  if (const std::string* binary = field(header, {"binarydata"}); binary && !parseBool(*binary))
    throw fileError(file, "BinaryData = False (voxels as text) is not supported; save the image as binary");
  const std::size_t bytes = io::checkedVolumeBytes(file, dims, *type);

  Volume volume;
  volume.dims = dims;
  volume.type = *type;
  if (const std::string* spacing = field(header, {"elementspacing", "elementsize"})) {
    auto values = parseNumbers(file, "ElementSpacing", *spacing, 3);
    volume.spacing = {std::abs(values[0]), std::abs(values[1]), std::abs(values[2])};
  }
  if (const std::string* origin = field(header, {"offset", "origin", "position"})) {
    auto values = parseNumbers(file, "Offset", *origin, 3);
    volume.origin = {values[0], values[1], values[2]};
  }
  if (const std::string* matrix = field(header, {"transformmatrix", "rotation", "orientation"})) {
    if (ndims != 3) throw fileError(file, "TransformMatrix is only supported for NDims = 3");
    auto m = parseNumbers(file, "TransformMatrix", *matrix, 9);
    glm::dmat3 direction;
    for (int axis = 0; axis < 3; ++axis) {
      glm::dvec3 column(m[axis * 3 + 0], m[axis * 3 + 1], m[axis * 3 + 2]);
      double norm = glm::length(column);
      direction[axis] = norm > 0.0 ? column / norm : column;
    }
    volume.direction = direction;
  }

  const std::string* msb = field(header, {"binarydatabyteordermsb", "elementbyteordermsb"});
  const bool bigEndian = msb && parseBool(*msb);
  const std::string* compressedText = field(header, {"compresseddata"});
  const bool compressed = compressedText && parseBool(*compressedText);
  std::int64_t headerSize = 0;
  if (const std::string* h = field(header, {"headersize"})) headerSize = wholeNumber(file, "HeaderSize", parseNumbers(file, "HeaderSize", *h, 1)[0], -1.0, 9.0e15);

  // Where the voxels are: inline after the header, or in a file next to it.
  const std::string& dataName = required("elementdatafile", "ElementDataFile");
  std::filesystem::path dataPath = path;
  std::uint64_t dataStart = header.dataStart;
  std::uint64_t dataFileBytes = fileBytes;
  const std::string dataNameLower = io::toLower(dataName);
  if (dataNameLower.rfind("list", 0) == 0)
    throw fileError(file, "ElementDataFile = LIST (one file per slice) is not supported; merge the slices first");
  if (dataName.find('%') != std::string::npos)
    throw fileError(file, "ElementDataFile names numbered slice files; this is not supported, merge them first");
  if (dataNameLower != "local") {
    std::filesystem::path named(dataName);
    dataPath = named.is_absolute() ? named : path.parent_path() / named;
    std::error_code ec;
    if (!std::filesystem::is_regular_file(dataPath, ec))
      throw fileError(file, "its data file " + dataPath.string() + " does not exist");
    dataFileBytes = io::fileSize(dataPath);
    dataStart = headerSize > 0 ? std::uint64_t(headerSize) : 0;
  }

  if (compressed) {
    std::uint64_t compressedBytes = dataFileBytes > dataStart ? dataFileBytes - dataStart : 0;
    if (const std::string* sizeText = field(header, {"compresseddatasize"})) {
      double declared = parseNumbers(file, "CompressedDataSize", *sizeText, 1)[0];
      if (declared < 0) throw fileError(file, "CompressedDataSize must not be negative");
      io::requireBytes(file, compressedBytes, std::uint64_t(declared), "compressed data");
      compressedBytes = std::uint64_t(declared);
    }
    io::requireCompressedCanHold(file, compressedBytes, bytes);
    io::requireWithinBudget(file, compressedBytes + bytes, "the compressed and the inflated voxels");
    std::vector<std::byte> packed = io::readFileRange(dataPath, dataStart, std::size_t(compressedBytes));
    volume.data = io::inflateExact(packed, bytes, file);
  } else {
    if (headerSize == -1) dataStart = dataFileBytes >= bytes ? dataFileBytes - bytes : 0;
    io::requireBytes(file, dataFileBytes > dataStart ? dataFileBytes - dataStart : 0, bytes, "voxels");
    volume.data = io::readFileRange(dataPath, dataStart, bytes);
  }
  io::toHostOrder(volume.data, scalarTypeSize(*type), bigEndian);
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
