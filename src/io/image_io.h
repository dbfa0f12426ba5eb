#pragma once
// Writing rendered images: 8-bit PNG, 16-bit PNG and float EXR, the format chosen from
// the output's extension. Every write goes to a temporary file beside the target that is
// renamed into place, so a failed or interrupted write never leaves a partial file.
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/image.h"

namespace voxray {

enum class ImageFormat { png8, png16, exr };

// The format for an output path: .png (8 or 16 bits, by `pngBitDepth`) or .exr (32-bit
// float, `pngBitDepth` ignored). nullopt for any other extension (case-insensitive).
std::optional<ImageFormat> imageFormatFor(const std::filesystem::path& path, int pngBitDepth = 8);

// Writes `image` in `format`: PNG as straight alpha (toRgba8 / toRgba16), EXR as the
// premultiplied linear floats exactly as rendered (channels R, G, B, A, FLOAT, lossless).
void writeImageAtomic(const std::filesystem::path& path, const Image& image, ImageFormat format);

// 16-bit RGBA (row 0 at the top, host-order samples) as a 16-bit PNG.
void writePng16Atomic(const std::filesystem::path& path, int width, int height, const std::vector<std::uint16_t>& rgba);
void writeExrAtomic(const std::filesystem::path& path, const Image& image);

// Calls `write` with a temporary path beside `path`, then renames it onto `path`. `write`
// throws Error on failure; then, or when the rename fails, the temporary file is removed
// and `path` is left as it was. `what` names the kind of file for messages ("PNG").
void writeFileAtomic(const std::filesystem::path& path, const std::string& what,
                     const std::function<void(const std::filesystem::path& tmp)>& write);
// The same for writers that take a stdio stream: `write` returns false on failure; a short
// write (disk full) is caught by the flush and close.
void writeStreamAtomic(const std::filesystem::path& path, const std::string& what,
                       const std::function<bool(std::FILE* stream)>& write);

// From now on SIGINT, SIGTERM and SIGHUP first remove the temporary file of a write in
// progress, then end the process as the signal would (Ctrl-C during a write leaves no
// hidden partial file either). For programs (the CLI); a library such as the Python module
// leaves the signals alone. SIGKILL cannot be caught: it can leave the temporary, never a
// partial file under the output's name.
void removeTemporaryOnSignal();

}  // namespace voxray
