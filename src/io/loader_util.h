#pragma once
// Helpers shared by the volume loaders: size checks against a memory budget, whole-file
// and byte-range reads that report truncation, byte swapping, and the final touches every
// loader applies to a volume. Everything throws voxray::Error("PATH: problem").
// Header-only (inline) so that the io library's source list in CMakeLists.txt stays as is.
#include <unistd.h>

#include <algorithm>
#include <array>
#include <bit>
#include <cctype>
#include <cmath>
#include <cstddef>
#include <cstdio>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <limits>
#include <span>
#include <string>
#include <system_error>
#include <vector>

#include "core/error.h"
#include "core/memory_budget.h"
#include "core/volume.h"

namespace voxray::io {

// The most bytes a loader will allocate for one volume: the memory budget
// (core/memory_budget.h: half the physical memory unless --max-memory sets it). A header
// asking for more is refused before anything is allocated.
inline std::uint64_t voxelByteBudget() { return memoryBudget(); }

// Throws naming `path` unless `bytes` (what the loader will hold at once) fits the budget.
inline void requireWithinBudget(const std::string& path, std::uint64_t bytes, const std::string& what) {
  if (const std::string over = overBudget(bytes); !over.empty()) throw fileError(path, what + " " + over);
}

// dims[0]*dims[1]*dims[2]*sizeof(type) with every dim positive, no overflow and within
// voxelByteBudget(); otherwise throws naming `path`.
inline std::size_t checkedVolumeBytes(const std::string& path, const std::array<std::int64_t, 3>& dims,
                                      ScalarType type) {
  const std::string dimsText =
      std::to_string(dims[0]) + " x " + std::to_string(dims[1]) + " x " + std::to_string(dims[2]);
  for (std::int64_t d : dims)
    if (d <= 0) throw fileError(path, "dimensions " + dimsText + " must all be positive");
  const std::uint64_t budget = voxelByteBudget();
  std::uint64_t bytes = scalarTypeSize(type);
  for (std::int64_t d : dims) {
    if (std::uint64_t(d) > budget / bytes)
      throw fileError(path, "dimensions " + dimsText + " of " + scalarTypeName(type) +
                                " exceed the memory budget of " + formatBytes(budget) +
                                " (--max-memory raises it); the header is probably corrupt, or crop the volume first");
    bytes *= std::uint64_t(d);
  }
  return std::size_t(bytes);
}

// Size of a regular file; throws "no such file" / "is not a regular file".
inline std::uint64_t fileSize(const std::filesystem::path& path) {
  std::error_code ec;
  auto status = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(status)) throw fileError(path.string(), "no such file");
  if (!std::filesystem::is_regular_file(status)) throw fileError(path.string(), "is not a regular file");
  std::uint64_t size = std::filesystem::file_size(path, ec);
  if (ec) throw fileError(path.string(), "cannot read its size (" + ec.message() + ")");
  return size;
}

// Throws "truncated" unless `available` >= `needed`.
inline void requireBytes(const std::string& path, std::uint64_t available, std::uint64_t needed,
                         const char* what) {
  if (available < needed)
    throw fileError(path, std::string("truncated: the header declares ") + std::to_string(needed) + " bytes of " +
                              what + " but the file holds only " + std::to_string(available));
}

// A deflate stream cannot inflate to more than about 1032 times its size, so a header that
// claims more than that is refused before the buffer is allocated.
inline void requireCompressedCanHold(const std::string& path, std::uint64_t compressedBytes,
                                     std::uint64_t needed) {
  constexpr std::uint64_t kMaxDeflateRatio = 1032;
  if (compressedBytes < needed / kMaxDeflateRatio)
    throw fileError(path, "truncated: " + std::to_string(compressedBytes) +
                              " compressed bytes cannot hold the declared " + std::to_string(needed) +
                              " bytes of voxels");
}

// Reads `count` bytes starting at `offset`; throws if the file holds fewer.
inline std::vector<std::byte> readFileRange(const std::filesystem::path& path, std::uint64_t offset,
                                            std::size_t count) {
  const std::uint64_t size = fileSize(path);
  if (offset > size) requireBytes(path.string(), 0, count, "voxels");
  requireBytes(path.string(), size - offset, count, "voxels");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw fileError(path.string(), "cannot open for reading");
  std::vector<std::byte> bytes(count);
  in.seekg(std::streamoff(offset));
  in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(count));
  if (std::size_t(in.gcount()) != count)
    requireBytes(path.string(), std::uint64_t(in.gcount()), count, "voxels");
  return bytes;
}

// Reads the whole file; throws if it is larger than `maxBytes`.
inline std::vector<std::byte> readWholeFile(const std::filesystem::path& path, std::uint64_t maxBytes) {
  const std::uint64_t size = fileSize(path);
  if (size > maxBytes)
    throw fileError(path.string(), "is " + formatBytes(size) + ", more than the " + formatBytes(maxBytes) +
                                       " this reader accepts");
  return readFileRange(path, 0, std::size_t(size));
}

// Reverses the bytes of each `elementSize`-byte element in place (1 is a no-op).
inline void swapBytes(std::span<std::byte> data, std::size_t elementSize) {
  if (elementSize <= 1) return;
  for (std::size_t i = 0; i + elementSize <= data.size(); i += elementSize)
    std::reverse(data.begin() + std::ptrdiff_t(i), data.begin() + std::ptrdiff_t(i + elementSize));
}

// Converts data stored with the given byte order to the host order.
inline void toHostOrder(std::span<std::byte> data, std::size_t elementSize, bool storedBigEndian) {
  if (storedBigEndian != (std::endian::native == std::endian::big)) swapBytes(data, elementSize);
}

// From a 3x3 map whose columns are the world steps of the index axes:
// spacing = column norms, direction = normalized columns. A zero column is left as is,
// so that validateVolume reports the degenerate geometry.
inline void setGeometryFromAxes(Volume& volume, const glm::dmat3& axes) {
  for (int c = 0; c < 3; ++c) {
    double norm = glm::length(axes[c]);
    volume.spacing[c] = norm;
    volume.direction[c] = (norm > 0.0 && std::isfinite(norm)) ? axes[c] / norm : axes[c];
  }
}

// Lower-case copy (for extensions and keywords).
inline std::string toLower(std::string text) {
  for (char& ch : text) ch = char(std::tolower(static_cast<unsigned char>(ch)));
  return text;
}

// Keeps messages to one line: control characters become spaces, runs of blanks collapse,
// the ends are trimmed.
inline std::string oneLine(const std::string& text) {
  std::string out;
  for (char ch : text) {
    bool blank = std::isspace(static_cast<unsigned char>(ch)) || std::iscntrl(static_cast<unsigned char>(ch));
    if (blank) {
      if (!out.empty() && out.back() != ' ') out += ' ';
    } else {
      out += ch;
    }
  }
  while (!out.empty() && out.back() == ' ') out.pop_back();
  return out;
}

// dst[i] = src[i] * slope + inter for `count` voxels of `type`: a rescale slope/intercept
// gives float32 voxels (the contract for rescaled volumes).
inline void rescaleToFloat(const std::byte* src, ScalarType type, std::size_t count, double slope, double inter,
                           float* dst) {
  visitScalarType(type, [&](auto tag) {
    using T = decltype(tag);
    const T* values = reinterpret_cast<const T*>(src);
    for (std::size_t i = 0; i < count; ++i) dst[i] = float(double(values[i]) * slope + inter);
  });
}

// Sets the source, computes the range and validates: the last step of every loader.
inline Volume finishVolume(Volume volume, const std::string& source) {
  volume.source = source;
  computeRange(volume);
  validateVolume(volume);
  return volume;
}

}  // namespace voxray::io
