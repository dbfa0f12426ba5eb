#pragma once
// A bit per trilinear cell of an integer volume: whether the cell's eight corners span a value
// in a given interval. Every value a trilinear sample takes inside a cell lies between its
// smallest and largest corner, so where the bit is 0 no sample in the cell can fall in the
// interval. The composite kernel uses it to leave out vectors of samples that cannot be
// visible under the TF before it interpolates them (chest composite: 68 % of the vectors in
// occupied bricks are wholly transparent). One bit a voxel: an eighth of an 8-bit volume.
#include <cstddef>
#include <cstdint>
#include <memory>

#include "core/volume.h"

namespace voxray {

struct CellMask {
  // Bit (i & 7) of byte i >> 3 is the cell whose lower corner is voxel i (in the volume's
  // order), with corners x .. min(x + 1, nx - 1), y .. min(y + 1, ny - 1) and z .. min(z + 1,
  // nz - 1): the cells that trilinear sampling reads. Four bytes of padding follow, for
  // 32-bit gathers.
  std::unique_ptr<std::uint8_t[]> bytes;
  std::size_t byte_count = 0;
  std::int64_t cells = 0;  // bits set
  bool empty() const { return byte_count == 0; }
  const std::uint8_t* data() const { return bytes.get(); }
  bool cell(std::size_t voxel) const { return (bytes[voxel >> 3] >> (voxel & 7)) & 1; }
};

// Whether cellMask can be built for `volume`: 8- and 16-bit integer voxels (a float volume's
// NaNs have no order to bound them by), and few enough voxels for 32-bit gather offsets.
bool cellMaskSupports(const Volume& volume);
// Bit set where the cell's smallest corner is at most `hi` and its largest at least `lo`
// (voxel values). Empty when !cellMaskSupports(volume). Vectorised (Highway, runtime
// dispatch) and built on `threads` threads (<= 0: every hardware thread): the brain's 35 M
// voxels in a few ms on two.
CellMask cellMask(const Volume& volume, double lo, double hi, int threads = 0);

}  // namespace voxray
