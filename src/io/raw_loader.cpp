// Headerless raw volumes: the layout (dims, type, byte order, spacing, offset) comes from
// the scene's `volume.raw` or the command line, not from the file.
#include "core/error.h"
#include "io/load_volume.h"
#include "io/loader_util.h"

namespace voxray {

Volume loadRaw(const std::filesystem::path& path, const RawLayout& layout) {
  const std::string file = path.string();
  const std::size_t bytes = io::checkedVolumeBytes(file, layout.dims, layout.type);
  const std::uint64_t size = io::fileSize(path);
  if (layout.offset > size || size - layout.offset < bytes)
    throw fileError(file, "too small for the raw layout: " + std::to_string(layout.dims[0]) + " x " +
                              std::to_string(layout.dims[1]) + " x " + std::to_string(layout.dims[2]) + " " +
                              scalarTypeName(layout.type) + " after " + std::to_string(layout.offset) +
                              " header bytes needs " + std::to_string(layout.offset + bytes) +
                              " bytes, the file has " + std::to_string(size) + "; check dims, type and offset");

  Volume volume;
  volume.dims = layout.dims;
  volume.type = layout.type;
  volume.spacing = layout.spacing;
  volume.data = io::readFileRange(path, layout.offset, bytes);
  io::toHostOrder(volume.data, scalarTypeSize(layout.type), layout.big_endian);
  return io::finishVolume(std::move(volume), file);
}

}  // namespace voxray
