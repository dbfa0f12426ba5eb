// NIfTI-1 and NIfTI-2 (.nii, .nii.gz). The nifti2 library parses the header and computes
// the qform/sform matrices; the raw header is checked first (the library prints to stderr
// on some bad headers), then shape, type and sizes against the file, and only then are
// the voxels read.
#include <nifti2_io.h>
#include <zlib.h>

#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstring>
#include <span>
#include <memory>
#include <mutex>

#include "core/error.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

namespace {

struct NiftiImageDeleter {
  void operator()(nifti_image* image) const { nifti_image_free(image); }
};
using NiftiImagePtr = std::unique_ptr<nifti_image, NiftiImageDeleter>;

// The library prints diagnostics to stderr unless its debug level is 0.
void silenceNiftiLibrary() {
  static std::once_flag once;
  std::call_once(once, [] { nifti_set_debug_level(0); });
}

std::optional<ScalarType> scalarTypeOfNifti(int datatype) {
  switch (datatype) {
    case DT_UINT8: return ScalarType::u8;
    case DT_INT8: return ScalarType::i8;
    case DT_UINT16: return ScalarType::u16;
    case DT_INT16: return ScalarType::i16;
    case DT_UINT32: return ScalarType::u32;
    case DT_INT32: return ScalarType::i32;
    case DT_FLOAT32: return ScalarType::f32;
    case DT_FLOAT64: return ScalarType::f64;
    default: return std::nullopt;
  }
}

Error unsupportedType(const std::string& file, int datatype) {
  const char* name = nifti_datatype_to_string(datatype);
  return fileError(file, std::string("has NIfTI datatype ") + (name ? name : "?") + " (" + std::to_string(datatype) +
                             "), which is not supported; use uint8/int8/uint16/int16/uint32/int32/float32/float64");
}

// World from index, following the NIfTI rules: the sform when its code is set, else the
// qform when its code is set, else plain pixdim scaling. NIfTI's RAS world is kept as is.
glm::dmat4 niftiWorldFromIndex(const nifti_image& image) {
  const nifti_dmat44* m = nullptr;
  if (image.sform_code > 0)
    m = &image.sto_xyz;
  else if (image.qform_code > 0)
    m = &image.qto_xyz;
  glm::dmat4 world(1.0);
  if (m) {
    for (int row = 0; row < 3; ++row)
      for (int col = 0; col < 4; ++col) world[col][row] = m->m[row][col];
    return world;
  }
  // Analyze-style header: pixdim only. A zero or missing pixdim means 1 mm.
  const double steps[3] = {image.dx, image.dy, image.dz};
  for (int a = 0; a < 3; ++a) {
    double step = std::abs(steps[a]);
    world[a][a] = (std::isfinite(step) && step > 0.0) ? step : 1.0;
  }
  return world;
}

bool hasRescale(const nifti_image& image) {
  double slope = image.scl_slope, inter = image.scl_inter;
  if (!std::isfinite(slope) || !std::isfinite(inter) || slope == 0.0) return false;  // 0: "not used"
  return !(slope == 1.0 && inter == 0.0);
}

// What the raw header says, read with zlib (which reads plain files as they are) before
// the library sees the file: the library prints to stderr, whatever its debug level, when
// dim[0] or the datatype is bad, and it silently turns a dim < 1 into 1.
struct RawNiftiHeader {
  std::array<std::int64_t, 8> dim{};
  int datatype = 0;
};

template <typename T>
T readField(const unsigned char* header, std::size_t offset, bool swapped) {
  T value;
  std::memcpy(&value, header + offset, sizeof value);
  if (swapped) io::swapBytes(std::as_writable_bytes(std::span(&value, 1)), sizeof value);
  return value;
}

RawNiftiHeader readRawHeader(const std::string& file) {
  unsigned char header[sizeof(nifti_2_header)] = {};
  gzFile stream = gzopen(file.c_str(), "rb");
  if (!stream) throw fileError(file, "cannot open for reading");
  const int got = gzread(stream, header, sizeof header);
  gzclose(stream);
  if (got < int(sizeof(nifti_1_header)))
    throw fileError(file, "too short for a NIfTI header (" + std::to_string(std::max(got, 0)) + " bytes)");

  std::int32_t size = readField<std::int32_t>(header, 0, false);
  const std::int32_t swappedSize = readField<std::int32_t>(header, 0, true);
  const bool swapped = size != 348 && size != 540 && (swappedSize == 348 || swappedSize == 540);
  if (swapped) size = swappedSize;
  RawNiftiHeader raw;
  if (size == 348) {
    const char* magic = reinterpret_cast<const char*>(header + offsetof(nifti_1_header, magic));
    if (std::memcmp(magic, "n+1", 4) != 0 && std::memcmp(magic, "ni1", 4) != 0)
      throw fileError(file, "not a NIfTI-1 file (bad magic; plain ANALYZE 7.5 is not supported)");
    for (int i = 0; i < 8; ++i)
      raw.dim[i] = readField<std::int16_t>(header, offsetof(nifti_1_header, dim) + 2 * i, swapped);
    raw.datatype = readField<std::int16_t>(header, offsetof(nifti_1_header, datatype), swapped);
  } else if (size == 540) {
    if (got < int(sizeof(nifti_2_header))) throw fileError(file, "too short for a NIfTI-2 header");
    const char* magic = reinterpret_cast<const char*>(header + offsetof(nifti_2_header, magic));
    if (std::memcmp(magic, "n+2", 4) != 0 && std::memcmp(magic, "ni2", 4) != 0)
      throw fileError(file, "not a NIfTI-2 file (bad magic)");
    for (int i = 0; i < 8; ++i)
      raw.dim[i] = readField<std::int64_t>(header, offsetof(nifti_2_header, dim) + 8 * i, swapped);
    raw.datatype = readField<std::int16_t>(header, offsetof(nifti_2_header, datatype), swapped);
  } else {
    throw fileError(file, "not a NIfTI-1/NIfTI-2 file (is it a .nii or .nii.gz?)");
  }
  if (raw.dim[0] < 1 || raw.dim[0] > 7)
    throw fileError(file, "corrupt header: dim[0] is " + std::to_string(raw.dim[0]) + ", must be 1..7");
  for (int axis = 1; axis <= raw.dim[0]; ++axis)
    if (raw.dim[axis] <= 0)
      throw fileError(file, "dimension " + std::to_string(axis) + " is " + std::to_string(raw.dim[axis]) +
                                "; dimensions must be positive (corrupt header?)");
  return raw;
}

// Reads the voxels of a checked header straight into the volume's buffer. This is done
// here, not with nifti_image_load, because the library replaces NaN and Inf floats by 0
// (the range must skip them instead) and would need a second, library-owned buffer.
// zlib reads .nii.gz and plain .nii alike.
std::vector<std::byte> readVoxels(const std::string& file, const nifti_image& h, std::size_t bytes) {
  const std::string imageFile = h.iname ? h.iname : file;
  gzFile stream = gzopen(imageFile.c_str(), "rb");
  if (!stream) throw fileError(file, "cannot open the voxel data " + imageFile);
  struct Closer {
    gzFile stream;
    ~Closer() { gzclose(stream); }
  } closer{stream};
  gzbuffer(stream, 1 << 17);
  if (h.iname_offset < 0 || gzseek(stream, z_off_t(h.iname_offset), SEEK_SET) != z_off_t(h.iname_offset))
    throw fileError(file, "truncated: the voxel data should start at byte " + std::to_string(h.iname_offset));
  std::vector<std::byte> data(bytes);
  std::size_t done = 0;
  while (done < bytes) {
    const unsigned chunk = unsigned(std::min<std::size_t>(bytes - done, std::size_t(1) << 30));
    const int got = gzread(stream, data.data() + done, chunk);
    if (got <= 0) break;
    done += std::size_t(got);
  }
  if (done < bytes)
    throw fileError(file, "truncated: the header declares " + std::to_string(bytes) + " bytes of voxels but only " +
                              std::to_string(done) + " could be read");
  // A gzip stream that inflates past the declared voxels disagrees with its header (as
  // io::inflateExact refuses for the other formats); zlib reads one byte further to tell.
  unsigned char extra = 0;
  if (gzdirect(stream) == 0 && gzread(stream, &extra, 1) > 0)
    throw fileError(file, "the compressed data holds more than the " + std::to_string(bytes) +
                              " bytes of voxels the header declares; the header and the data disagree");
  return data;
}

}  // namespace

Volume loadNifti(const std::filesystem::path& path) {
  const std::string file = path.string();
  const std::uint64_t onDisk = io::fileSize(path);
  silenceNiftiLibrary();

  const RawNiftiHeader raw = readRawHeader(file);
  if (!scalarTypeOfNifti(raw.datatype)) throw unsupportedType(file, raw.datatype);

  NiftiImagePtr image(nifti_image_read(file.c_str(), /*read_data=*/0));
  if (!image) throw fileError(file, "not a readable NIfTI-1/NIfTI-2 header (is the file a .nii or .nii.gz?)");

  // Shape: 3D scalar only.
  const nifti_image& h = *image;
  if (h.nu > 1 || h.nv > 1 || h.nw > 1)
    throw fileError(file, "holds vector or multi-component data (dim[5..7] = " + std::to_string(h.nu) + ", " +
                              std::to_string(h.nv) + ", " + std::to_string(h.nw) +
                              "); only scalar 3D volumes are supported, extract one component first");
  if (h.nt > 1)
    throw fileError(file, "is a 4D series with " + std::to_string(h.nt) +
                              " time points; only single 3D volumes are supported, extract one volume first");
  const auto nativeType = scalarTypeOfNifti(h.datatype);
  if (!nativeType) throw unsupportedType(file, h.datatype);
  const std::array<std::int64_t, 3> dims{h.nx, h.ny, h.nz};
  const std::size_t bytes = io::checkedVolumeBytes(file, dims, *nativeType);
  if (h.nbyper != int(scalarTypeSize(*nativeType)) || std::uint64_t(h.nvox) != std::uint64_t(bytes / h.nbyper))
    throw fileError(file, "inconsistent header (voxel count or bytes per voxel)");
  const bool rescale = hasRescale(h);
  if (rescale)  // the stored voxels and their float32 rescale are held at once
    io::requireWithinBudget(file, bytes + io::checkedVolumeBytes(file, dims, ScalarType::f32),
                            "the stored voxels and their float32 rescale");

  // Does the file hold that many bytes? Exact for .nii; a bound for .nii.gz.
  const bool compressed = io::toLower(path.extension().string()) == ".gz";
  if (h.iname && file == h.iname) {
    if (compressed)
      io::requireCompressedCanHold(file, onDisk, bytes);
    else
      io::requireBytes(file, onDisk > std::uint64_t(h.iname_offset) ? onDisk - h.iname_offset : 0, bytes, "voxels");
  }

  std::vector<std::byte> native = readVoxels(file, h, bytes);
  if (h.byteorder != nifti_short_order()) io::swapBytes(native, scalarTypeSize(*nativeType));  // file vs CPU order
  Volume volume;
  volume.dims = dims;
  const glm::dmat4 world = niftiWorldFromIndex(h);
  io::setGeometryFromAxes(volume, glm::dmat3(world));
  volume.origin = glm::dvec3(world[3]);
  if (rescale) {
    volume.type = ScalarType::f32;
    volume.data.resize(io::checkedVolumeBytes(file, dims, ScalarType::f32));
    io::rescaleToFloat(native.data(), *nativeType, bytes / h.nbyper, h.scl_slope, h.scl_inter, volume.voxels<float>());
  } else {
    volume.type = *nativeType;
    volume.data = std::move(native);
  }
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
