// FrameStallWatch: camera.frame_timeout_ms judged on a simulated gantry that
// moves as the simulator's does (50 Hz reports, frames every 0.25 s along x,
// a row change that overruns the row's end in x before it moves in y).
#include "daemon/lifecycle/frame_stall.h"

#include <cmath>
#include <optional>
#include <vector>

#include <gtest/gtest.h>

namespace combwatch::daemon {
namespace {

constexpr int64_t kMs = 1000000;
// 640 x 360 px at 25 px/mm: a 25.6 x 14.4 mm footprint, rows change at 0.3 of its height.
const FrameStallWatch::Footprint kFootprint = FrameStallWatch::FootprintOf(640, 360, 25.0, 25.0, 0.3);

struct Gantry {
  double x = 0, y = 0;
};

// Plays reports every 20 ms from t0 to t1 along `path` (linear in time from
// a to b) and returns the stalls seen.
std::vector<FrameStallWatch::Stall> Move(FrameStallWatch& w, int64_t t0_ms, int64_t t1_ms, Gantry a, Gantry b) {
  std::vector<FrameStallWatch::Stall> stalls;
  for (int64_t t = t0_ms; t <= t1_ms; t += 20) {
    const double u = t1_ms == t0_ms ? 1.0 : double(t - t0_ms) / double(t1_ms - t0_ms);
    if (auto s = w.Report(t * kMs, a.x + u * (b.x - a.x), a.y + u * (b.y - a.y))) stalls.push_back(*s);
  }
  return stalls;
}

TEST(FrameStall, FootprintComesFromTheScansGeometry) {
  EXPECT_DOUBLE_EQ(kFootprint.row_travel_mm, 25.6);
  EXPECT_NEAR(kFootprint.row_change_mm, 0.3 * 14.4, 1e-12);
  const auto unknown = FrameStallWatch::FootprintOf(0, 0, 25.0, 25.0, 0.3);
  EXPECT_EQ(unknown.row_travel_mm, 1.0);
  EXPECT_EQ(unknown.row_change_mm, 1.0);
}

TEST(FrameStall, ARowWithoutFramesIsOneStall) {
  FrameStallWatch w(600, kFootprint);
  w.ScanStarted(0);
  w.Frame(0);
  // 25 mm/s along x, no frame for 2 s: 50 mm travelled, stalled once.
  const auto stalls = Move(w, 0, 2000, {0, 0}, {50, 0});
  ASSERT_EQ(stalls.size(), 1u);
  EXPECT_GT(stalls[0].silent_ns, 600 * kMs);
  EXPECT_GE(stalls[0].row_motion_mm, 25.6);
  EXPECT_LT(stalls[0].row_motion_mm, 27.0);  // reported when it happened, not at the end
  EXPECT_NE(stalls[0].ToString().find("along its row"), std::string::npos);
  // A frame re-arms it.
  w.Frame(2000 * kMs);
  EXPECT_EQ(Move(w, 2000, 4000, {50, 0}, {100, 0}).size(), 1u);
}

TEST(FrameStall, FramesEveryQuarterSecondAreNoStall) {
  FrameStallWatch w(100, kFootprint);  // a timeout far below the frame interval
  w.ScanStarted(0);
  int stalls = 0;
  for (int k = 0; k < 16; ++k) {
    w.Frame(k * 250 * kMs);
    stalls += int(Move(w, k * 250, k * 250 + 240, {k * 6.2, 0}, {k * 6.2 + 6.0, 0}).size());
  }
  EXPECT_EQ(stalls, 0) << "a timeout alone, without a footprint's travel, is not a stall";
}

TEST(FrameStall, ARowChangeThatOverrunsInXIsNoStall) {
  FrameStallWatch w(200, kFootprint);
  w.ScanStarted(0);
  w.Frame(0);
  // Overrun the row's end by 0.7 of a footprint, move one row in y, come back.
  std::vector<FrameStallWatch::Stall> stalls = Move(w, 0, 500, {0, 0}, {18, 0});
  for (auto s : Move(w, 520, 1500, {18, 0}, {18, 11.6})) stalls.push_back(s);
  for (auto s : Move(w, 1520, 3000, {18, 11.6}, {-30, 11.6})) stalls.push_back(s);  // back along the next row, past x = -25.6
  EXPECT_TRUE(stalls.empty()) << stalls.front().ToString();
  // The next row's first frame re-arms it: a stall there is seen again.
  w.Frame(3000 * kMs);
  EXPECT_EQ(Move(w, 3000, 5000, {-30, 11.6}, {-80, 11.6}).size(), 1u);
}

TEST(FrameStall, APausedGantryOrNoScanIsNoStall) {
  FrameStallWatch w(200, kFootprint);
  w.ScanStarted(0);
  w.Frame(0);
  EXPECT_TRUE(Move(w, 0, 10000, {5, 0}, {5, 0}).empty());  // ten seconds at rest
  w.ScanStopped();
  EXPECT_TRUE(Move(w, 10000, 14000, {5, 0}, {200, 0}).empty());  // moving home after the scan
  // A scan that starts and never sees a frame stalls from its start.
  w.ScanStarted(14000 * kMs);
  EXPECT_EQ(Move(w, 14000, 16000, {200, 0}, {150, 0}).size(), 1u);
}

TEST(FrameStall, AClockStepMakesASilenceLongerButNoTravel) {
  FrameStallWatch w(600, kFootprint);
  w.ScanStarted(0);
  w.Frame(0);
  // The reports jump 30 s ahead between frames; the gantry moved 6 mm.
  EXPECT_TRUE(Move(w, 30000, 30240, {0, 0}, {6, 0}).empty());
}

}  // namespace
}  // namespace combwatch::daemon
