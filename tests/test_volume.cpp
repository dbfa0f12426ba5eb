#include <gtest/gtest.h>

#include "core/volume.h"

using namespace voxray;

TEST(Volume, WorldExtentIsDimsTimesSpacing) {
  Volume v = makeVolume({4, 5, 6}, ScalarType::u8, {1.0, 2.0, 0.5});
  auto b = v.worldBounds();
  EXPECT_DOUBLE_EQ(b[1].x - b[0].x, 4.0);
  EXPECT_DOUBLE_EQ(b[1].y - b[0].y, 10.0);
  EXPECT_DOUBLE_EQ(b[1].z - b[0].z, 3.0);
}
