#include "core/scan/clock_steps.h"

#include <gtest/gtest.h>

#include <random>
#include <vector>

namespace combwatch {
namespace {

constexpr int64_t kMs = 1'000'000;
constexpr int64_t kS = 1'000'000'000;
constexpr int64_t kEpoch = 1723716000LL * kS;  // the wall clock at the stream's start
constexpr int64_t kBoot = 5000 * kS;           // the monotonic clock then

// One item of a stream: when it happened (true wall time), how it was
// stamped (after any clock step) and when it was received (monotonic).
struct Item {
  int64_t true_ns, stamped_ns, received_ns;
};

// A 50 Hz stream of `n` items with receipt delays of 0-20 ms; the stamping
// clock steps by `step_ns` at item `step_at` (none when step_at < 0).
std::vector<Item> Stream(int n, int step_at = -1, int64_t step_ns = 0, uint32_t seed = 1) {
  std::mt19937 rng(seed);
  std::uniform_int_distribution<int64_t> delay(0, 20 * kMs);
  std::vector<Item> items;
  int64_t received = kBoot;
  for (int i = 0; i < n; ++i) {
    const int64_t t = kEpoch + i * 20 * kMs;
    const int64_t stamped = t + (step_at >= 0 && i >= step_at ? step_ns : 0);
    received = std::max(received, kBoot + (t - kEpoch) + delay(rng));
    items.push_back({t, stamped, received});
  }
  return items;
}

struct Mapped {
  std::vector<int64_t> timeline;
  std::vector<ClockStep> steps;
};

Mapped MapAll(const std::vector<Item>& items, ClockStepOptions options = {}) {
  ClockStepFilter filter(options);
  Mapped m;
  for (const Item& it : items) {
    std::optional<ClockStep> step;
    m.timeline.push_back(filter.Map(it.stamped_ns, it.received_ns, &step));
    if (step) m.steps.push_back(*step);
  }
  return m;
}

// Largest |timeline - true time| over the items.
int64_t WorstError(const std::vector<Item>& items, const Mapped& m) {
  int64_t worst = 0;
  for (size_t i = 0; i < items.size(); ++i) worst = std::max(worst, std::abs(m.timeline[i] - items[i].true_ns));
  return worst;
}

TEST(ClockSteps, SteadyStreamIsLeftAlone) {
  const auto items = Stream(2000);
  const Mapped m = MapAll(items);
  EXPECT_TRUE(m.steps.empty());
  EXPECT_EQ(WorstError(items, m), 0);
}

TEST(ClockSteps, ForwardStepIsRemovedWithinTheDelayJitter) {
  const auto items = Stream(1000, 400, 30 * kS);
  const Mapped m = MapAll(items);
  ASSERT_EQ(m.steps.size(), 1u);
  EXPECT_EQ(m.steps[0].timestamp_ns, items[400].stamped_ns);
  EXPECT_NEAR(double(m.steps[0].step_ns), 30.0 * kS, 20.0 * kMs);
  EXPECT_LE(WorstError(items, m), 20 * kMs);
}

TEST(ClockSteps, TheStepIsRefinedByTheLeastDelayedItemsAfterIt) {
  for (int64_t step : {30 * kS, -30 * kS}) {
    auto items = Stream(1000, 400, step, 7);
    items[400].received_ns += 15 * kMs;  // the item that shows the step came late
    const Mapped m = MapAll(items);
    ASSERT_EQ(m.steps.size(), 1u);
    // A second after the step the removal is as good as the reference
    // before it: the least delayed of ~50 items (0-20 ms each).
    int64_t worst_later = 0;
    for (size_t i = 460; i < items.size(); ++i)
      worst_later = std::max(worst_later, std::abs(m.timeline[i] - items[i].true_ns));
    EXPECT_LE(worst_later, 2 * kMs) << step;
    for (size_t i = 1; i < m.timeline.size(); ++i) ASSERT_GT(m.timeline[i], m.timeline[i - 1]) << i;
  }
}

TEST(ClockSteps, BackwardStepKeepsTheTimelineIncreasing) {
  for (int64_t step : {-30 * kS, -500 * kMs}) {
    const auto items = Stream(1000, 400, step);
    const Mapped m = MapAll(items);
    ASSERT_EQ(m.steps.size(), 1u) << step;
    EXPECT_NEAR(double(m.steps[0].step_ns), double(step), 20.0 * kMs);
    EXPECT_LE(WorstError(items, m), 20 * kMs) << step;
    for (size_t i = 1; i < m.timeline.size(); ++i) ASSERT_GT(m.timeline[i], m.timeline[i - 1]) << i;
  }
}

TEST(ClockSteps, SeveralStepsAddUp) {
  auto items = Stream(1500, 300, 10 * kS);
  for (size_t i = 900; i < items.size(); ++i) items[i].stamped_ns -= 25 * kS;  // then 25 s back
  const Mapped m = MapAll(items);
  ASSERT_EQ(m.steps.size(), 2u);
  // Each removal errs by its detecting item's delay (up to 20 ms here); they add.
  EXPECT_LE(WorstError(items, m), 40 * kMs);
}

TEST(ClockSteps, AStalledReaderIsNotAStep) {
  // The reader stops for 3 s, then takes the backlog at once: every item of
  // it is late, none is a step (delays only lower the offset).
  auto items = Stream(1000);
  for (int i = 300; i < 450; ++i) items[i].received_ns = items[449].true_ns - kEpoch + kBoot + 1 * kMs;
  // A 15 s backlog, longer than the window, drained quickly.
  const int64_t drained = items[899].true_ns - kEpoch + kBoot;
  for (int i = 500; i < 900; ++i) items[i].received_ns = drained + (i - 500) * 10'000;
  const Mapped m = MapAll(items);
  EXPECT_TRUE(m.steps.empty());
  EXPECT_EQ(WorstError(items, m), 0);
}

TEST(ClockSteps, AStepDuringAPauseLongerThanTheWindowIsSeen) {
  auto items = Stream(600);
  // Items 300.. happen 60 s later than the stream suggests (the gantry stood
  // still) and their clock stepped forward 5 s meanwhile.
  for (size_t i = 300; i < items.size(); ++i) {
    items[i].true_ns += 60 * kS;
    items[i].received_ns += 60 * kS;
    items[i].stamped_ns = items[i].true_ns + 5 * kS;
  }
  const Mapped m = MapAll(items);
  ASSERT_EQ(m.steps.size(), 1u);
  EXPECT_LE(WorstError(items, m), 20 * kMs);
}

TEST(ClockSteps, PacedReplayRateScalesTheReceiptClock) {
  // A replay at twice the recorded pace: items arrive at half the recorded spacing.
  auto items = Stream(1000, 600, -8 * kS);
  for (auto& it : items) it.received_ns = kBoot + (it.received_ns - kBoot) / 2;
  ClockStepOptions o;
  o.rate = 2;
  const Mapped m = MapAll(items, o);
  ASSERT_EQ(m.steps.size(), 1u);
  EXPECT_LE(WorstError(items, m), 40 * kMs);  // delays count twice on the item clock
}

TEST(ClockSteps, OffLeavesTimestampsAlone) {
  const auto items = Stream(500, 100, 30 * kS);
  ClockStepOptions o;
  o.rate = 0;
  const Mapped m = MapAll(items, o);
  EXPECT_TRUE(m.steps.empty());
  for (size_t i = 0; i < items.size(); ++i) EXPECT_EQ(m.timeline[i], items[i].stamped_ns);
}

TEST(ClockSteps, StepsBelowTheThresholdAreNotRemoved) {
  const auto items = Stream(1000, 400, 100 * kMs);
  EXPECT_TRUE(MapAll(items).steps.empty());
}

TEST(ClockSteps, OptionsValidate) {
  std::string why;
  EXPECT_TRUE(ClockStepOptions{}.IsValid(&why));
  ClockStepOptions o;
  o.rate = -1;
  EXPECT_FALSE(o.IsValid(&why));
  o = {};
  o.threshold_ns = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("threshold"), std::string::npos);
}

}  // namespace
}  // namespace combwatch
