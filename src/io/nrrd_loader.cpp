// NRRD (.nrrd with attached data, .nhdr with detached data files) through teem's nrrd
// library. teem reads the header (skipping the data) so that shape, type and sizes are
// checked before anything large is allocated; only then does it load the voxels, swapping
// them to host order and inflating gzip data to exactly the declared size.
//
// World coordinates are kept as the file writes them (its "space", e.g. RAS or LPS, is not
// converted): space directions give spacing and direction, space origin the origin. Files
// without space directions fall back to the per-axis spacings (1 where absent).
#include <teem/nrrd.h>

#include <cmath>
#include <memory>
#include <mutex>

#include "core/error.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

struct NrrdDeleter {
  void operator()(Nrrd* nrrd) const { nrrdNuke(nrrd); }
};
struct NrrdIoDeleter {
  void operator()(NrrdIoState* nio) const { nrrdIoStateNix(nio); }
};
using NrrdPtr = std::unique_ptr<Nrrd, NrrdDeleter>;
using NrrdIoPtr = std::unique_ptr<NrrdIoState, NrrdIoDeleter>;

// teem queues its errors in biff, one line per level of its call stack, the outermost
// first. The innermost line names the actual problem: keep that one, minus its
// "[nrrd] functionName: " prefix, and free the text.
std::string takeTeemError() {
  char* text = biffGetDone(NRRD);
  if (!text) return "unknown teem error";
  std::string all = text;
  free(text);
  std::string best;
  std::size_t start = 0;
  while (start < all.size()) {
    std::size_t end = all.find('\n', start);
    if (end == std::string::npos) end = all.size();
    std::string line = io::oneLine(all.substr(start, end - start));
    start = end + 1;
    if (line.rfind("[nrrd] ", 0) == 0) line.erase(0, 7);
    if (std::size_t colon = line.find(": "); colon != std::string::npos && line.find(' ') > colon) line.erase(0, colon + 2);
    if (!line.empty() && line != "trouble" && line.back() != ':') best = line;
  }
  return best.empty() ? io::oneLine(all) : best;
}

// teem's default verbosity (1) prints warnings such as "file not at EOF" to stderr.
void silenceTeem() {
  static std::once_flag once;
  std::call_once(once, [] { nrrdStateVerboseIO = 0; });
}

std::optional<ScalarType> scalarTypeOfNrrd(int type) {
  switch (type) {
    case nrrdTypeUChar: return ScalarType::u8;
    case nrrdTypeChar: return ScalarType::i8;
    case nrrdTypeUShort: return ScalarType::u16;
    case nrrdTypeShort: return ScalarType::i16;
    case nrrdTypeUInt: return ScalarType::u32;
    case nrrdTypeInt: return ScalarType::i32;
    case nrrdTypeFloat: return ScalarType::f32;
    case nrrdTypeDouble: return ScalarType::f64;
    default: return std::nullopt;
  }
}

std::string nrrdTypeText(int type) {
  switch (type) {
    case nrrdTypeLLong: return "int64";
    case nrrdTypeULLong: return "uint64";
    case nrrdTypeBlock: return "block";
    default: return "type " + std::to_string(type);
  }
}

// The three axes that make up the volume, fastest first. Non-spatial axes (colour,
// vector, time...) are allowed only with size 1, since they do not change the memory order.
std::array<unsigned, 3> pickSpatialAxes(const std::string& file, const Nrrd& nrrd) {
  std::vector<unsigned> spatial, extra;
  if (nrrd.spaceDim > 0) {
    for (unsigned a = 0; a < nrrd.dim; ++a)
      (std::isfinite(nrrd.axis[a].spaceDirection[0]) ? spatial : extra).push_back(a);
  } else {
    // No space information: the axes of size > 1 are the volume, unless their kind says
    // otherwise (colour, vector, list...); pad with size-1 axes.
    for (unsigned a = 0; a < nrrd.dim; ++a) {
      const int kind = nrrd.axis[a].kind;
      const bool domain = kind == nrrdKindUnknown || kind == nrrdKindDomain || kind == nrrdKindSpace;
      (nrrd.axis[a].size > 1 && domain ? spatial : extra).push_back(a);
    }
    for (auto it = extra.begin(); spatial.size() < 3 && it != extra.end();) {
      if (nrrd.axis[*it].size == 1) {
        spatial.push_back(*it);
        it = extra.erase(it);
      } else {
        ++it;
      }
    }
    std::sort(spatial.begin(), spatial.end());
  }
  for (unsigned a : extra)
    if (nrrd.axis[a].size > 1)
      throw fileError(file, "axis " + std::to_string(a) + " of size " + std::to_string(nrrd.axis[a].size) +
                                " is not spatial (components, colour or time); only scalar 3D volumes are "
                                "supported, extract one component first (e.g. unu slice)");
  if (spatial.size() < 3 || nrrd.dim < 3)
    throw fileError(file, "is " + std::to_string(spatial.size()) +
                              "D; voxray renders 3D volumes (a single image cannot be ray marched)");
  if (spatial.size() > 3)
    throw fileError(file, "has " + std::to_string(spatial.size()) + " axes of size > 1; only 3D volumes are supported");
  return {spatial[0], spatial[1], spatial[2]};
}

// Data files named by a detached header, resolved as teem does (relative to the header).
std::vector<std::filesystem::path> detachedDataFiles(const std::filesystem::path& header, const NrrdIoState& nio) {
  std::vector<std::filesystem::path> files;
  if (!nio.dataFNArr) return files;
  for (unsigned i = 0; i < nio.dataFNArr->len; ++i) {
    std::filesystem::path name(nio.dataFN[i]);
    files.push_back(name.is_absolute() ? name : header.parent_path() / name);
  }
  return files;
}

// Refuses a header that promises more voxels than its data file(s) can hold, before teem
// allocates the buffer. Exact enough for raw; a bound for gzip; skipped where unknowable.
void checkDataFilesCanHold(const std::string& file, const std::filesystem::path& path, const NrrdIoState& nio,
                           std::uint64_t bytes, std::uint64_t voxels) {
  if (nio.dataFNFormat) return;  // numbered data files: teem checks each as it reads
  std::uint64_t available = 0;
  std::vector<std::filesystem::path> files = detachedDataFiles(path, nio);
  if (files.empty()) files.push_back(path);
  for (const auto& dataFile : files) {
    std::error_code ec;
    auto size = std::filesystem::file_size(dataFile, ec);
    if (ec) throw fileError(file, "cannot read the data file " + dataFile.string() + " (" + ec.message() + ")");
    available += size;
  }
  if (nio.encoding == nrrdEncodingRaw)
    io::requireBytes(file, available, bytes, "voxels");
  else if (nio.encoding == nrrdEncodingGzip)
    io::requireCompressedCanHold(file, available, bytes);
  else if (nio.encoding && std::string(nio.encoding->name) == "ascii")
    io::requireBytes(file, available, voxels, "ASCII voxels (at least one character each)");
}

}  // namespace

Volume loadNrrd(const std::filesystem::path& path) {
  const std::string file = path.string();
  io::fileSize(path);  // a clear "no such file" before teem's wording
  silenceTeem();

  // Pass 1: the header only.
  NrrdPtr header(nrrdNew());
  NrrdIoPtr headerIo(nrrdIoStateNew());
  headerIo->skipData = AIR_TRUE;
  if (nrrdLoad(header.get(), file.c_str(), headerIo.get()))
    throw fileError(file, "not a readable NRRD header: " + takeTeemError());

  const auto type = scalarTypeOfNrrd(header->type);
  if (!type)
    throw fileError(file, "voxel type " + nrrdTypeText(header->type) +
                              " is not supported (use 8/16/32-bit integers, float or double)");
  if (header->spaceDim > 0 && header->spaceDim != 3)
    throw fileError(file, "has a " + std::to_string(header->spaceDim) +
                              "-dimensional space; only 3D volumes are supported");
  const std::array<unsigned, 3> axes = pickSpatialAxes(file, *header);
  std::array<std::int64_t, 3> dims{};
  for (int a = 0; a < 3; ++a) {
    size_t size = header->axis[axes[a]].size;
    dims[a] = size > size_t(INT64_MAX) ? -1 : std::int64_t(size);
  }
  const std::size_t bytes = io::checkedVolumeBytes(file, dims, *type);
  checkDataFilesCanHold(file, path, *headerIo, bytes, bytes / scalarTypeSize(*type));
  // teem reads into its own buffer, which is copied into the volume: both are held at once.
  io::requireWithinBudget(file, 2 * std::uint64_t(bytes), "teem's buffer and the volume's copy of the voxels");

  Volume volume;
  volume.dims = dims;
  volume.type = *type;
  if (header->spaceDim == 3) {
    glm::dmat3 steps(0.0);
    for (int a = 0; a < 3; ++a)
      for (int r = 0; r < 3; ++r) steps[a][r] = header->axis[axes[a]].spaceDirection[r];
    io::setGeometryFromAxes(volume, steps);
    for (int r = 0; r < 3; ++r)
      volume.origin[r] = std::isfinite(header->spaceOrigin[r]) ? header->spaceOrigin[r] : 0.0;
  } else {
    for (int a = 0; a < 3; ++a) {
      double spacing = header->axis[axes[a]].spacing;
      volume.spacing[a] = std::isfinite(spacing) && spacing != 0.0 ? std::abs(spacing) : 1.0;
    }
  }

  // Pass 2: the voxels.
  NrrdPtr full(nrrdNew());
  if (nrrdLoad(full.get(), file.c_str(), nullptr))
    throw fileError(file, "truncated or unreadable voxel data: " + takeTeemError());
  if (!full->data || nrrdElementNumber(full.get()) * nrrdElementSize(full.get()) != bytes)
    throw fileError(file, "the voxel data changed between reading the header and the data");
  const auto* voxels = static_cast<const std::byte*>(full->data);
  volume.data.assign(voxels, voxels + bytes);
  full.reset();
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
