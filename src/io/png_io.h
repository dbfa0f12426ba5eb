#pragma once
#include <cstdint>
#include <filesystem>
#include <vector>

#include <glm/glm.hpp>

namespace voxray {

struct Rgba8Image {
  int width = 0, height = 0;
  std::vector<std::uint8_t> rgba;  // row 0 at the top
};

// Reads a PNG as 8-bit RGBA. Throws Error "PATH: problem" on failure.
Rgba8Image readPng(const std::filesystem::path& path);

// Writes 8-bit RGBA to a temporary file beside `path`, then renames it into place,
// so that a failed or interrupted write never leaves a partial PNG behind.
void writePngAtomic(const std::filesystem::path& path, int width, int height, const std::vector<std::uint8_t>& rgba);

}  // namespace voxray
