#include "io/png_io.h"

#include <cerrno>
#include <cstdio>
#include <cstdint>
#include <cstring>
#include <fstream>
#include <vector>
#include <string>

#include <stb_image.h>
#include <stb_image_write.h>

#include "core/error.h"
#include "io/image_io.h"

namespace voxray {

Rgba8Image readPng(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw fileError(path.string(), "no such file");
  // stb_image allocates what a chunk or the header declares before reading it, so a few
  // bytes could ask for gigabytes (found by fuzz/fuzz_png). The file is read first; every
  // chunk must fit in it; deflate expands at most about 1032 times, and each row holds at
  // least a filter byte and one bit per pixel, so a header declaring more than the file can
  // hold is refused, as is an image of more than 2^26 pixels (a LUT is one row).
  const std::uint64_t fileBytes = std::filesystem::file_size(path, ec);
  constexpr std::uint64_t kMaxFileBytes = std::uint64_t(256) << 20;
  if (ec || fileBytes > kMaxFileBytes) throw fileError(path.string(), "cannot read image: larger than 256 MiB");
  std::vector<unsigned char> bytes(fileBytes);
  {
    std::ifstream in(path, std::ios::binary);
    if (!in.read(reinterpret_cast<char*>(bytes.data()), std::streamsize(bytes.size())))
      throw fileError(path.string(), "cannot read the file");
  }
  constexpr unsigned char kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (bytes.size() >= 8 && std::memcmp(bytes.data(), kSignature, 8) == 0) {
    for (std::size_t pos = 8; pos + 8 <= bytes.size();) {
      const std::uint64_t length = std::uint64_t(bytes[pos]) << 24 | std::uint64_t(bytes[pos + 1]) << 16 |
                                   std::uint64_t(bytes[pos + 2]) << 8 | bytes[pos + 3];
      if (length + 12 > bytes.size() - pos)
        throw fileError(path.string(), "corrupt PNG: a chunk declares " + std::to_string(length) +
                                           " bytes, more than the file holds");
      pos += std::size_t(length) + 12;
    }
  }
  int w = 0, h = 0, channels = 0;
  const int size = int(bytes.size());
  if (stbi_info_from_memory(bytes.data(), size, &w, &h, &channels)) {
    const std::uint64_t minRaw = std::uint64_t(h) * (1 + (std::uint64_t(w) + 7) / 8);
    constexpr std::uint64_t kMaxPixels = std::uint64_t(1) << 26;
    if (std::uint64_t(w) * std::uint64_t(h) > kMaxPixels || minRaw / 1032 > fileBytes)
      throw fileError(path.string(), "corrupt PNG header: " + std::to_string(w) + " x " + std::to_string(h) +
                                         " pixels in a file of " + std::to_string(fileBytes) + " bytes");
  }
  unsigned char* pixels = stbi_load_from_memory(bytes.data(), size, &w, &h, &channels, 4);
  if (!pixels) throw fileError(path.string(), std::string("cannot read image: ") + stbi_failure_reason());
  Rgba8Image image;
  image.width = w;
  image.height = h;
  image.rgba.assign(pixels, pixels + std::size_t(w) * std::size_t(h) * 4);
  stbi_image_free(pixels);
  return image;
}

namespace {
void appendToFile(void* context, void* data, int size) {
  // A short write sets the stream's error flag, which writeStreamAtomic checks with ferror.
  std::fwrite(data, 1, std::size_t(size), static_cast<std::FILE*>(context));
}
}  // namespace

void writePngAtomic(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgba) {
  writeStreamAtomic(path, "PNG", [&](std::FILE* f) {
    return stbi_write_png_to_func(appendToFile, f, width, height, 4, rgba.data(), width * 4) != 0;
  });
}

}  // namespace voxray
