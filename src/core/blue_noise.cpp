#include "core/blue_noise.h"

namespace voxray {

const std::array<float, kBlueNoiseSize * kBlueNoiseSize>& blueNoise() {
  static const std::array<float, kBlueNoiseSize * kBlueNoiseSize> table = {
#include "core/blue_noise_table.h"
  };
  return table;
}

}  // namespace voxray
