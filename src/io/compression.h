#pragma once
// zlib/gzip decompression with a size cap, for the loaders whose formats store deflated
// voxels (MetaImage CompressedData, vtk.js data/<id>.gz).
#include <cstddef>
#include <span>
#include <string>
#include <vector>

namespace voxray::io {

// Inflates a zlib or gzip stream (detected from its header; concatenated gzip members are
// followed) into exactly `expectedBytes` bytes. Never writes past that size: a stream that
// ends early is reported as truncated, one that holds more as disagreeing with the header.
// Errors are voxray::Error naming `path`.
std::vector<std::byte> inflateExact(std::span<const std::byte> compressed, std::size_t expectedBytes,
                                    const std::string& path);

}  // namespace voxray::io
