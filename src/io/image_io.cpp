// Output images: the atomic temp-file-and-rename, 16-bit PNG with libpng (stb writes only
// 8 bits) and float EXR with OpenEXR.
#include "io/image_io.h"

#include <png.h>
#include <unistd.h>

#include <OpenEXR/ImfChannelList.h>
#include <OpenEXR/ImfFrameBuffer.h>
#include <OpenEXR/ImfHeader.h>
#include <OpenEXR/ImfOutputFile.h>

#include <cerrno>
#include <csetjmp>
#include <csignal>
#include <cstring>
#include <exception>

#include "core/error.h"
#include "io/loader_util.h"
#include "io/png_io.h"

namespace voxray {

std::optional<ImageFormat> imageFormatFor(const std::filesystem::path& path, int pngBitDepth) {
  const std::string extension = io::toLower(path.extension().string());
  if (extension == ".png") return pngBitDepth == 16 ? ImageFormat::png16 : ImageFormat::png8;
  if (extension == ".exr") return ImageFormat::exr;
  return std::nullopt;
}

namespace {

// The temporary file being written, for the signal handler (which may only read it): the
// name is stored before the flag is set, and the flag cleared before the name changes.
char g_temporary[4096];
volatile std::sig_atomic_t g_temporary_set = 0;

extern "C" void removeTemporaryAndDie(int signal) {
  if (g_temporary_set) ::unlink(g_temporary);
  std::signal(signal, SIG_DFL);
  std::raise(signal);
}

// Marks `tmp` as the write in progress while it lives.
struct TemporaryInProgress {
  explicit TemporaryInProgress(const std::filesystem::path& tmp) {
    const std::string& name = tmp.native();
    if (name.size() >= sizeof g_temporary) return;
    std::memcpy(g_temporary, name.c_str(), name.size() + 1);
    g_temporary_set = 1;
  }
  ~TemporaryInProgress() { g_temporary_set = 0; }
};

}  // namespace

void removeTemporaryOnSignal() {
  for (int signal : {SIGINT, SIGTERM, SIGHUP}) std::signal(signal, removeTemporaryAndDie);
}

void writeFileAtomic(const std::filesystem::path& path, const std::string& what,
                     const std::function<void(const std::filesystem::path& tmp)>& write) {
  std::filesystem::path dir = path.parent_path().empty() ? std::filesystem::path(".") : path.parent_path();
  std::error_code ec;
  if (!std::filesystem::is_directory(dir, ec)) throw fileError(path.string(), "the output folder does not exist");
  // Built by appending: GCC 12 warns falsely (-Wrestrict) on "." + string + ... here.
  std::string tmp_name = ".";
  tmp_name += path.filename().string();
  tmp_name += ".tmp";
  tmp_name += std::to_string(::getpid());
  const std::filesystem::path tmp = dir / tmp_name;
  TemporaryInProgress in_progress(tmp);
  try {
    write(tmp);
  } catch (...) {
    std::filesystem::remove(tmp, ec);
    throw;
  }
  std::filesystem::rename(tmp, path, ec);
  if (ec) {
    std::filesystem::remove(tmp, ec);
    throw fileError(path.string(), "cannot move the finished " + what + " into place: " + ec.message());
  }
}

void writeStreamAtomic(const std::filesystem::path& path, const std::string& what,
                       const std::function<bool(std::FILE* stream)>& write) {
  writeFileAtomic(path, what, [&](const std::filesystem::path& tmp) {
    std::FILE* f = std::fopen(tmp.c_str(), "wb");
    if (!f) throw fileError(path.string(), std::string("cannot write: ") + std::strerror(errno));
    bool ok = write(f);
    bool flushed = std::fflush(f) == 0 && !std::ferror(f);
    bool closed = std::fclose(f) == 0;
    if (!ok || !flushed || !closed) throw fileError(path.string(), "writing the " + what + " failed (disk full?)");
  });
}

namespace {

// libpng reports errors by longjmp; this keeps its message instead of printing it.
struct PngMessage {
  char text[256] = "";
};
void pngError(png_structp png, png_const_charp message) {
  auto* sink = static_cast<PngMessage*>(png_get_error_ptr(png));
  std::snprintf(sink->text, sizeof sink->text, "%s", message);
  png_longjmp(png, 1);
}
void pngWarning(png_structp, png_const_charp) {}

// Only trivially destructible objects live across the setjmp, as longjmp requires.
bool writePng16(std::FILE* f, int width, int height, png_bytepp rows, PngMessage& message) {
  png_structp png = png_create_write_struct(PNG_LIBPNG_VER_STRING, &message, pngError, pngWarning);
  if (!png) return false;
  png_infop info = png_create_info_struct(png);
  if (!info || setjmp(png_jmpbuf(png))) {
    png_destroy_write_struct(&png, &info);
    return false;
  }
  png_init_io(png, f);
  png_set_IHDR(png, info, png_uint_32(width), png_uint_32(height), 16, PNG_COLOR_TYPE_RGB_ALPHA, PNG_INTERLACE_NONE,
               PNG_COMPRESSION_TYPE_DEFAULT, PNG_FILTER_TYPE_DEFAULT);
  png_write_info(png, info);
  png_write_image(png, rows);
  png_write_end(png, info);
  png_destroy_write_struct(&png, &info);
  return true;
}

}  // namespace

void writePng16Atomic(const std::filesystem::path& path, int width, int height,
                      const std::vector<std::uint16_t>& rgba) {
  // PNG stores 16-bit samples big-endian.
  std::vector<png_byte> bytes(rgba.size() * 2);
  for (std::size_t i = 0; i < rgba.size(); ++i) {
    bytes[2 * i] = png_byte(rgba[i] >> 8);
    bytes[2 * i + 1] = png_byte(rgba[i] & 0xff);
  }
  std::vector<png_bytep> rows(static_cast<std::size_t>(height));
  for (int y = 0; y < height; ++y) rows[std::size_t(y)] = bytes.data() + std::size_t(y) * std::size_t(width) * 8;
  writeStreamAtomic(path, "PNG", [&](std::FILE* f) {
    PngMessage message;
    if (writePng16(f, width, height, rows.data(), message)) return true;
    throw fileError(path.string(), std::string("writing the 16-bit PNG failed: ") +
                                       (message.text[0] ? message.text : "libpng could not start"));
  });
}

void writeExrAtomic(const std::filesystem::path& path, const Image& image) {
  writeFileAtomic(path, "EXR", [&](const std::filesystem::path& tmp) {
    try {
      Imf::Header header(image.width, image.height);  // ZIP compression: lossless
      const char* names[4] = {"R", "G", "B", "A"};
      Imf::FrameBuffer frame;
      char* base = const_cast<char*>(reinterpret_cast<const char*>(image.pixels.data()));
      for (int c = 0; c < 4; ++c) {
        header.channels().insert(names[c], Imf::Channel(Imf::FLOAT));
        frame.insert(names[c], Imf::Slice(Imf::FLOAT, base + c * sizeof(float), sizeof(glm::vec4),
                                          sizeof(glm::vec4) * std::size_t(image.width)));
      }
      Imf::OutputFile out(tmp.c_str(), header);
      out.setFrameBuffer(frame);
      out.writePixels(image.height);
    } catch (const std::exception& e) {
      throw fileError(path.string(), "writing the EXR failed: " + io::oneLine(e.what()));
    }
  });
}

void writeImageAtomic(const std::filesystem::path& path, const Image& image, ImageFormat format) {
  switch (format) {
    case ImageFormat::png8: return writePngAtomic(path, image.width, image.height, toRgba8(image));
    case ImageFormat::png16: return writePng16Atomic(path, image.width, image.height, toRgba16(image));
    case ImageFormat::exr: return writeExrAtomic(path, image);
  }
}

}  // namespace voxray
