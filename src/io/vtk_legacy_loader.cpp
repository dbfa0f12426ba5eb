// Legacy VTK files (.vtk), DATASET STRUCTURED_POINTS with one SCALARS array of point
// data, ASCII or BINARY (binary legacy VTK is always big-endian). The format is a few
// keyword lines, so it is parsed here rather than pulling in VTK itself.
#include <charconv>
#include <cmath>
#include <limits>
#include <map>

#include "core/error.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

// Walks the file: whitespace-separated words for the header, then the data.
class Cursor {
 public:
  Cursor(const std::string& file, const std::vector<std::byte>& bytes)
      : file_(file), text_(reinterpret_cast<const char*>(bytes.data())), size_(bytes.size()) {}

  // The rest of the current line (without the newline), moving to the next line.
  std::string line() {
    std::size_t start = pos_;
    while (pos_ < size_ && text_[pos_] != '\n') ++pos_;
    std::string out(text_ + start, pos_ - start);
    if (pos_ < size_) ++pos_;
    if (!out.empty() && out.back() == '\r') out.pop_back();
    return out;
  }

  // The next whitespace-separated word; empty at the end of the file.
  std::string word() {
    skipSpace();
    std::size_t start = pos_;
    while (pos_ < size_ && !isSpace(text_[pos_])) ++pos_;
    return std::string(text_ + start, pos_ - start);
  }

  std::string keyword() { return io::toLower(word()); }

  double number(const char* what) {
    std::string w = word();
    double value = 0;
    auto [ptr, ec] = std::from_chars(w.data(), w.data() + w.size(), value);
    if (w.empty() || ec != std::errc() || ptr != w.data() + w.size() || !std::isfinite(value))
      throw fileError(file_, std::string("expected a number for ") + what + ", found \"" +
                                 io::oneLine(w.substr(0, 40)) + "\"");
    return value;
  }

  std::int64_t integer(const char* what) {
    double value = number(what);
    if (value != std::floor(value) || std::abs(value) > 9.0e15)
      throw fileError(file_, std::string(what) + " must be a whole number");
    return std::int64_t(value);
  }

  // Skips the rest of the line the last word was on (binary data starts after it).
  void skipToNextLine() {
    while (pos_ < size_ && text_[pos_] != '\n') ++pos_;
    if (pos_ < size_) ++pos_;
  }

  void skipSpace() {
    while (pos_ < size_ && isSpace(text_[pos_])) ++pos_;
  }
  std::size_t position() const { return pos_; }
  std::size_t remaining() const { return size_ - pos_; }
  const char* here() const { return text_ + pos_; }
  const char* end() const { return text_ + size_; }
  void advance(std::size_t n) { pos_ += n; }

 private:
  static bool isSpace(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r' || c == '\f' || c == '\v'; }
  std::string file_;
  const char* text_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

std::optional<ScalarType> scalarTypeOfVtk(const std::string& name) {
  static const std::map<std::string, ScalarType> kTypes = {
      {"unsigned_char", ScalarType::u8}, {"char", ScalarType::i8},          {"unsigned_short", ScalarType::u16},
      {"short", ScalarType::i16},        {"unsigned_int", ScalarType::u32}, {"int", ScalarType::i32},
      {"float", ScalarType::f32},        {"double", ScalarType::f64},
  };
  auto it = kTypes.find(name);
  if (it == kTypes.end()) return std::nullopt;
  return it->second;
}

// Parses `count` ASCII numbers into voxels of type T, checking each fits T.
template <typename T>
void parseAsciiValues(const std::string& file, Cursor& cursor, std::size_t count, const std::string& typeName,
                      T* out) {
  for (std::size_t i = 0; i < count; ++i) {
    cursor.skipSpace();
    if (cursor.remaining() == 0)
      throw fileError(file, "truncated: POINT_DATA declares " + std::to_string(count) + " values, the file holds " +
                                std::to_string(i));
    const char* begin = cursor.here();
    const char* stop = begin;
    while (stop < cursor.end() && !std::isspace(static_cast<unsigned char>(*stop))) ++stop;
    bool ok = false;
    if constexpr (std::is_floating_point_v<T>) {
      auto [ptr, ec] = std::from_chars(begin, stop, out[i]);
      ok = ec == std::errc() && ptr == stop;
    } else {
      // Integers may be written as "12" or "12.0".
      double value = 0;
      auto [ptr, ec] = std::from_chars(begin, stop, value);
      ok = ec == std::errc() && ptr == stop && value == std::floor(value) &&
           value >= double(std::numeric_limits<T>::lowest()) && value <= double(std::numeric_limits<T>::max());
      out[i] = T(ok ? value : 0);
    }
    if (!ok)
      throw fileError(file, "value " + std::to_string(i) + " (\"" +
                                io::oneLine(std::string(begin, std::min<std::size_t>(stop - begin, 40))) +
                                "\") is not a valid " + typeName + " number");
    cursor.advance(std::size_t(stop - begin));
  }
}

}  // namespace

Volume loadVtkLegacy(const std::filesystem::path& path) {
  const std::string file = path.string();
  // The file's bytes and the voxels are held at once and must fit the budget together, so
  // a file larger than the budget is refused before it is read.
  io::requireWithinBudget(file, io::fileSize(path), "the file's bytes");
  const std::vector<std::byte> bytes = io::readWholeFile(path, io::voxelByteBudget());
  Cursor cursor(file, bytes);

  const std::string magic = cursor.line();
  if (magic.rfind("# vtk DataFile Version", 0) != 0)
    throw fileError(file, "not a legacy VTK file (the first line must be \"# vtk DataFile Version ...\")");
  cursor.line();  // title
  const std::string encoding = io::toLower(io::oneLine(cursor.line()));
  if (encoding != "ascii" && encoding != "binary")
    throw fileError(file, "third line must be ASCII or BINARY, found \"" + io::oneLine(encoding.substr(0, 40)) + "\"");
  const bool binary = encoding == "binary";

  if (cursor.keyword() != "dataset") throw fileError(file, "expected a DATASET line after the ASCII/BINARY line");
  const std::string dataset = cursor.word();
  if (io::toLower(dataset) != "structured_points")
    throw fileError(file, "DATASET " + io::oneLine(dataset.substr(0, 40)) +
                              " is not supported; only STRUCTURED_POINTS (image data) can be rendered as a volume");

  Volume volume;
  std::array<std::int64_t, 3> dims{0, 0, 0};
  bool haveDims = false;
  std::int64_t pointCount = -1;
  for (;;) {
    std::string key = cursor.keyword();
    if (key.empty()) throw fileError(file, "ends before the SCALARS data");
    if (key == "dimensions") {
      for (auto& d : dims) d = cursor.integer("DIMENSIONS");
      io::checkedVolumeBytes(file, dims, ScalarType::u8);  // positive and not absurd
      haveDims = true;
    } else if (key == "spacing" || key == "aspect_ratio") {
      for (int a = 0; a < 3; ++a) volume.spacing[a] = std::abs(cursor.number("SPACING"));
    } else if (key == "origin") {
      for (int a = 0; a < 3; ++a) volume.origin[a] = cursor.number("ORIGIN");
    } else if (key == "point_data") {
      pointCount = cursor.integer("POINT_DATA");
      if (pointCount <= 0) throw fileError(file, "POINT_DATA must be a positive point count");
    } else if (key == "cell_data") {
      throw fileError(file, "holds CELL_DATA; only point data (SCALARS under POINT_DATA) is supported");
    } else if (key == "field") {
      throw fileError(file, "holds FIELD data; only SCALARS point data is supported");
    } else if (key == "scalars") {
      break;
    } else if (key == "vectors" || key == "normals" || key == "tensors" || key == "color_scalars" ||
               key == "texture_coordinates") {
      throw fileError(file, "holds " + key + " data; only single-component SCALARS are supported");
    } else {
      throw fileError(file, "unexpected keyword \"" + io::oneLine(key.substr(0, 40)) + "\" in the header");
    }
  }
  if (!haveDims) throw fileError(file, "no DIMENSIONS line before SCALARS");
  if (pointCount < 0) throw fileError(file, "no POINT_DATA line before SCALARS");

  cursor.word();  // array name
  const std::string typeName = cursor.keyword();
  const auto type = scalarTypeOfVtk(typeName);
  if (!type)
    throw fileError(file, "SCALARS type " + io::oneLine(typeName.substr(0, 40)) +
                              " is not supported (use unsigned_char, char, short, unsigned_short, int, "
                              "unsigned_int, float or double)");
  // The optional component count is on the SCALARS line; LOOKUP_TABLE follows.
  std::string next = cursor.keyword();
  if (!next.empty() && next != "lookup_table") {
    std::int64_t components = 0;
    auto [ptr, ec] = std::from_chars(next.data(), next.data() + next.size(), components);
    if (ec != std::errc() || ptr != next.data() + next.size())
      throw fileError(file, "bad SCALARS line: expected a component count or LOOKUP_TABLE, found \"" +
                                io::oneLine(next.substr(0, 40)) + "\"");
    if (components != 1)
      throw fileError(file, "SCALARS has " + std::to_string(components) +
                                " components; only single-component scalars are supported");
    next = cursor.keyword();
  }
  if (next != "lookup_table") throw fileError(file, "expected a LOOKUP_TABLE line after SCALARS");
  cursor.word();  // table name

  const std::size_t dataBytes = io::checkedVolumeBytes(file, dims, *type);
  const std::size_t count = dataBytes / scalarTypeSize(*type);
  if (std::uint64_t(pointCount) != count)
    throw fileError(file, "POINT_DATA " + std::to_string(pointCount) + " does not match DIMENSIONS (" +
                              std::to_string(count) + " points)");
  io::requireWithinBudget(file, bytes.size() + dataBytes, "the file's text and its voxels");
  volume.dims = dims;
  volume.type = *type;
  if (binary) {
    cursor.skipToNextLine();
    io::requireBytes(file, cursor.remaining(), dataBytes, "binary voxels");
    const auto* start = bytes.data() + cursor.position();
    volume.data.assign(start, start + dataBytes);
    io::toHostOrder(volume.data, scalarTypeSize(*type), /*storedBigEndian=*/true);
  } else {
    if (cursor.remaining() < count)  // each value needs at least one character
      io::requireBytes(file, cursor.remaining(), count, "ASCII voxels (one character or more each)");
    volume.data.resize(dataBytes);
    visitScalarType(*type, [&](auto tag) {
      using T = decltype(tag);
      parseAsciiValues<T>(file, cursor, count, typeName, reinterpret_cast<T*>(volume.data.data()));
    });
  }
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
