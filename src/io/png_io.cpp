#include "io/png_io.h"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <string>

#include <stb_image.h>
#include <stb_image_write.h>

#include "core/error.h"
#include "io/image_io.h"

namespace voxray {

Rgba8Image readPng(const std::filesystem::path& path) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec)) throw fileError(path.string(), "no such file");
  int w = 0, h = 0, channels = 0;
  unsigned char* pixels = stbi_load(path.c_str(), &w, &h, &channels, 4);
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
