// vtk.js "HttpDataSet" image data: a folder with index.json (geometry and array
// descriptions) and data/<id>.gz (or an uncompressed data/<id>) holding the voxels.
//
// vtk.js keeps `direction` as a gl-matrix mat3, which is column-major: numbers 0..2 are the
// world direction of the i axis, 3..5 of j, 6..8 of k.
#include <cmath>
#include <map>

#include <nlohmann/json.hpp>

#include "core/error.h"
#include "core/json_text.h"
#include "io/compression.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

using nlohmann::json;

constexpr std::uint64_t kMaxIndexBytes = std::uint64_t(64) << 20;

std::optional<ScalarType> scalarTypeOfTypedArray(const std::string& name) {
  static const std::map<std::string, ScalarType> kTypes = {
      {"Uint8Array", ScalarType::u8},     {"Uint8ClampedArray", ScalarType::u8}, {"Int8Array", ScalarType::i8},
      {"Uint16Array", ScalarType::u16},   {"Int16Array", ScalarType::i16},       {"Uint32Array", ScalarType::u32},
      {"Int32Array", ScalarType::i32},    {"Float32Array", ScalarType::f32},     {"Float64Array", ScalarType::f64},
  };
  auto it = kTypes.find(name);
  if (it == kTypes.end()) return std::nullopt;
  return it->second;
}

// n numbers from a JSON array, or the fallback when the key is absent.
template <std::size_t N>
std::array<double, N> numbers(const std::string& file, const json& object, const char* key,
                              const std::array<double, N>& fallback) {
  if (!object.contains(key)) return fallback;
  const json& value = object.at(key);
  if (!value.is_array() || value.size() != N)
    throw fileError(file, std::string("index.json: \"") + key + "\" must be an array of " + std::to_string(N) +
                              " numbers");
  std::array<double, N> out{};
  for (std::size_t i = 0; i < N; ++i) {
    if (!value[i].is_number()) throw fileError(file, std::string("index.json: \"") + key + "\" holds a non-number");
    out[i] = value[i].get<double>();
    if (!std::isfinite(out[i])) throw fileError(file, std::string("index.json: \"") + key + "\" is not finite");
  }
  return out;
}

// The scalars array: the one registered with setScalars, else the first point array.
const json& scalarArray(const std::string& file, const json& index) {
  if (!index.contains("pointData") || !index["pointData"].contains("arrays") || !index["pointData"]["arrays"].is_array() ||
      index["pointData"]["arrays"].empty())
    throw fileError(file, "index.json has no pointData arrays");
  const json& arrays = index["pointData"]["arrays"];
  for (const json& entry : arrays)
    if (entry.contains("data") && entry["data"].contains("ref") &&
        entry["data"]["ref"].value("registration", "") == "setScalars")
      return entry["data"];
  if (!arrays[0].contains("data")) throw fileError(file, "index.json: pointData array without \"data\"");
  return arrays[0]["data"];
}

}  // namespace

Volume loadVtkJs(const std::filesystem::path& folderOrIndex) {
  const std::filesystem::path folder =
      folderOrIndex.filename() == "index.json" ? folderOrIndex.parent_path() : folderOrIndex;
  const std::string file = folder.string();
  const std::filesystem::path indexPath = folder / "index.json";
  std::error_code ec;
  if (!std::filesystem::exists(folder, ec)) throw fileError(file, "no such file");
  if (!std::filesystem::exists(indexPath, ec))
    throw fileError(file, "not a vtk.js dataset: no index.json in the folder");

  const std::vector<std::byte> text = io::readWholeFile(indexPath, kMaxIndexBytes);
  json index;
  try {
    index = json::parse(reinterpret_cast<const char*>(text.data()), reinterpret_cast<const char*>(text.data()) + text.size());
  } catch (const json::exception& e) {
    throw fileError(file, "index.json is not valid JSON (" + io::oneLine(e.what()) + ")");
  }
  if (!index.is_object()) throw fileError(file, "index.json does not hold a JSON object");

  try {
    if (const std::string cls = index.value("vtkClass", "vtkImageData"); cls != "vtkImageData")
      throw fileError(file, "index.json describes a " + io::oneLine(cls) + "; only vtkImageData volumes are supported");
    if (!index.contains("extent")) throw fileError(file, "index.json has no \"extent\"");
    const auto extent = numbers<6>(file, index, "extent", {});
    const auto spacing = numbers<3>(file, index, "spacing", {1, 1, 1});
    const auto origin = numbers<3>(file, index, "origin", {0, 0, 0});
    const auto direction = numbers<9>(file, index, "direction", {1, 0, 0, 0, 1, 0, 0, 0, 1});

    std::array<std::int64_t, 3> dims{};
    for (int a = 0; a < 3; ++a) {
      double lo = extent[2 * a], hi = extent[2 * a + 1];
      if (lo != std::floor(lo) || hi != std::floor(hi) || std::abs(lo) > 9e15 || std::abs(hi) > 9e15)
        throw fileError(file, "index.json: \"extent\" must hold whole numbers");
      dims[a] = std::int64_t(hi) - std::int64_t(lo) + 1;
    }

    const json& array = scalarArray(file, index);
    const std::string typeName = array.value("dataType", "");
    const auto type = scalarTypeOfTypedArray(typeName);
    if (!type)
      throw fileError(file, "dataType \"" + io::oneLine(typeName) +
                                "\" is not supported (use Int8/Uint8/Int16/Uint16/Int32/Uint32/Float32/Float64Array)");
    const int components = array.value("numberOfComponents", 1);
    if (components != 1)
      throw fileError(file, "the scalars have " + std::to_string(components) +
                                " components; only single-component volumes are supported");
    const std::size_t bytes = io::checkedVolumeBytes(file, dims, *type);
    const std::size_t count = bytes / scalarTypeSize(*type);
    if (array.contains("size") && array["size"].get<double>() != double(count))
      throw fileError(file, "index.json: the array size " + jsonText(array["size"]) + " does not match the extent (" +
                                std::to_string(count) + " voxels)");
    if (!array.contains("ref") || !array["ref"].contains("id"))
      throw fileError(file, "index.json: the scalars array has no \"ref\" to its data file");
    const json& ref = array["ref"];
    const std::string encode = ref.value("encode", "LittleEndian");
    if (encode != "LittleEndian" && encode != "BigEndian")
      throw fileError(file, "index.json: encode \"" + io::oneLine(encode) + "\" is not supported");
    const std::string id = ref["id"].get<std::string>();
    if (id.empty() || id.find('/') != std::string::npos || id.find("..") != std::string::npos)
      throw fileError(file, "index.json: bad data id \"" + io::oneLine(id) + "\"");
    const std::filesystem::path dataDir = folder / ref.value("basepath", "data");

    Volume volume;
    volume.dims = dims;
    volume.type = *type;
    const std::filesystem::path gzPath = dataDir / (id + ".gz");
    const std::filesystem::path rawPath = dataDir / id;
    if (std::filesystem::is_regular_file(gzPath, ec)) {
      const std::uint64_t packedBytes = io::fileSize(gzPath);
      io::requireCompressedCanHold(file, packedBytes, bytes);
      io::requireWithinBudget(file, packedBytes + bytes, "the compressed and the inflated voxels");
      const std::vector<std::byte> packed = io::readWholeFile(gzPath, io::voxelByteBudget());
      volume.data = io::inflateExact(packed, bytes, gzPath.string());
    } else if (std::filesystem::is_regular_file(rawPath, ec)) {
      const std::uint64_t size = io::fileSize(rawPath);
      io::requireBytes(rawPath.string(), size, bytes, "voxels");
      if (size != bytes)
        throw fileError(rawPath.string(), "holds " + std::to_string(size) + " bytes but index.json declares " +
                                              std::to_string(bytes));
      volume.data = io::readFileRange(rawPath, 0, bytes);
    } else {
      throw fileError(file, "the data file " + gzPath.string() + " (or without .gz) is missing");
    }
    io::toHostOrder(volume.data, scalarTypeSize(*type), encode == "BigEndian");

    // The direction columns are meant to be unit vectors but are stored rounded (headsq:
    // 0.866, 0.5), so normalize them and keep the spacing exactly as written.
    for (int a = 0; a < 3; ++a) {
      glm::dvec3 column(direction[3 * a], direction[3 * a + 1], direction[3 * a + 2]);
      double norm = glm::length(column);
      if (norm > 0.0) column /= norm;
      volume.direction[a] = spacing[a] < 0 ? -column : column;
      volume.spacing[a] = std::abs(spacing[a]);
    }
    const glm::dmat3 axes = volume.direction * glm::dmat3(glm::dvec3(volume.spacing.x, 0, 0),
                                                          glm::dvec3(0, volume.spacing.y, 0),
                                                          glm::dvec3(0, 0, volume.spacing.z));
    // Voxel (0,0,0) of the volume is the extent's first index.
    const glm::dvec3 first(extent[0], extent[2], extent[4]);
    volume.origin = glm::dvec3(origin[0], origin[1], origin[2]) + axes * first;
    return io::finishVolume(std::move(volume), file);
  } catch (const json::exception& e) {
    throw fileError(file, "index.json has an unexpected structure (" + io::oneLine(e.what()) + ")");
  }
}

}  // namespace voxray
