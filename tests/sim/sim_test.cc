#include "sim/sim.h"

#include <gtest/gtest.h>

namespace combwatch::sim {
namespace {
TEST(SimPreset, Small) {
  auto o = SimOptions::Preset("small");
  ASSERT_TRUE(o.ok());
}
}  // namespace
}  // namespace combwatch::sim
