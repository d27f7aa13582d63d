#include "drivers/gpio/gpio_lines.h"

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>

namespace combwatch::drivers {
namespace {

constexpr int64_t kMs = 1000000;
using Kind = ScanControlEvent::Kind;

// A chip whose edges, level and output the test controls and observes.
struct FakeChipState {
  bool open = false;
  bool input_high = false;
  std::vector<GpioEdge> edges;
  std::vector<bool> writes;  // physical levels written to the fault line
  bool fail_open = false;
  bool fail_read = false;
};

class FakeChip : public GpioChip {
 public:
  explicit FakeChip(std::shared_ptr<FakeChipState> s) : s_(std::move(s)) {}
  Status Open(const GpioOptions& options) override {
    if (s_->fail_open) return Error{"gpio " + options.chip + ": cannot open chip: No such file or directory"};
    s_->open = true;
    return Status::Ok();
  }
  void Close() override { s_->open = false; }
  int InputEventFd() const override { return 42; }
  Result<std::vector<GpioEdge>> ReadEdges() override {
    if (s_->fail_read) return Error{"gpio fake line 3: reading edge events: Input/output error"};
    std::vector<GpioEdge> out;
    out.swap(s_->edges);
    for (const auto& e : out) s_->input_high = e.rising;
    return out;
  }
  Result<bool> ReadInput() override { return s_->input_high; }
  Status WriteOutput(bool high) override {
    s_->writes.push_back(high);
    return Status::Ok();
  }

 private:
  std::shared_ptr<FakeChipState> s_;
};

struct Rig {
  std::shared_ptr<FakeChipState> state = std::make_shared<FakeChipState>();
  int64_t now_ns = 1000 * kMs;
  std::unique_ptr<GpioLines> lines;

  explicit Rig(GpioOptions options) {
    lines = MakeGpioLines(options, std::make_unique<FakeChip>(state), [this] { return now_ns; });
  }
  void Edge(bool rising, int64_t at_ns) { state->edges.push_back({rising, at_ns}); }
  std::vector<ScanControlEvent> Events() {
    auto r = lines->ReadEvents();
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    return r.ok() ? *r : std::vector<ScanControlEvent>{};
  }
};

GpioOptions InputOnly(int debounce_ms, bool active_low = false) {
  GpioOptions o;
  o.scan_active_line = 3;
  o.scan_active_low = active_low;
  o.debounce_ms = debounce_ms;
  return o;
}

TEST(Gpio, EdgesBecomeStartAndStopWithoutDebounce) {
  Rig rig(InputOnly(0));
  ASSERT_TRUE(rig.lines->Open().ok());
  EXPECT_EQ(rig.lines->EventFd(), 42);
  rig.Edge(true, 1001 * kMs);
  rig.Edge(false, 1005 * kMs);
  auto events = rig.Events();
  ASSERT_EQ(events.size(), 2u);
  EXPECT_EQ(events[0].kind, Kind::kStart);
  EXPECT_EQ(events[0].timestamp_ns, 1001 * kMs);
  EXPECT_EQ(events[1].kind, Kind::kStop);
  EXPECT_EQ(events[1].timestamp_ns, 1005 * kMs);
  EXPECT_EQ(events[0].scan_number, -1);
  // A repeated level (a missed edge) is no new event.
  rig.Edge(false, 1006 * kMs);
  EXPECT_TRUE(rig.Events().empty());
}

TEST(Gpio, BouncesSettleIntoOneEventStampedAtTheStableEdge) {
  Rig rig(InputOnly(20));
  ASSERT_TRUE(rig.lines->Open().ok());
  rig.now_ns = 1010 * kMs;
  rig.Edge(true, 1000 * kMs);
  rig.Edge(false, 1002 * kMs);
  rig.Edge(true, 1004 * kMs);
  EXPECT_TRUE(rig.Events().empty());  // held only 6 ms so far
  ASSERT_TRUE(PendingUntilNs(*rig.lines).has_value());
  EXPECT_EQ(*PendingUntilNs(*rig.lines), 1024 * kMs);
  rig.now_ns = 1030 * kMs;  // the loop timer calls again
  auto events = rig.Events();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, Kind::kStart);
  EXPECT_EQ(events[0].timestamp_ns, 1004 * kMs);
  EXPECT_FALSE(PendingUntilNs(*rig.lines).has_value());
}

TEST(Gpio, AGlitchShorterThanTheDebounceIsIgnored) {
  Rig rig(InputOnly(20));
  ASSERT_TRUE(rig.lines->Open().ok());
  rig.Edge(true, 1000 * kMs);
  rig.Edge(false, 1005 * kMs);
  rig.now_ns = 1100 * kMs;
  EXPECT_TRUE(rig.Events().empty());
  // A later edge settles a level held long enough between edges.
  rig.Edge(true, 1200 * kMs);
  rig.Edge(false, 1300 * kMs);
  rig.now_ns = 1310 * kMs;
  auto events = rig.Events();
  ASSERT_EQ(events.size(), 1u);  // the start (held 100 ms); the stop is still pending
  EXPECT_EQ(events[0].kind, Kind::kStart);
  rig.now_ns = 1400 * kMs;
  events = rig.Events();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, Kind::kStop);
  EXPECT_EQ(events[0].timestamp_ns, 1300 * kMs);
}

TEST(Gpio, ActiveLowInvertsLevelsAndTheLevelAtOpenIsTheBaseline) {
  Rig rig(InputOnly(0, /*active_low=*/true));
  rig.state->input_high = false;  // low = active: a scan is running at start
  ASSERT_TRUE(rig.lines->Open().ok());
  auto active = rig.lines->ScanActive();
  ASSERT_TRUE(active.ok());
  ASSERT_TRUE(active->has_value());
  EXPECT_TRUE(**active);
  EXPECT_TRUE(rig.Events().empty());  // no event for the level found at Open
  rig.Edge(true, 1001 * kMs);        // high = inactive
  auto events = rig.Events();
  ASSERT_EQ(events.size(), 1u);
  EXPECT_EQ(events[0].kind, Kind::kStop);
}

TEST(Gpio, FaultLineIsDrivenInactiveAtOpenThenAsAsked) {
  GpioOptions o;
  o.fault_line = 5;
  Rig rig(o);
  ASSERT_TRUE(rig.lines->Open().ok());
  EXPECT_EQ(rig.lines->EventFd(), -1);
  ASSERT_TRUE(rig.lines->SetFault(true).ok());
  ASSERT_TRUE(rig.lines->SetFault(false).ok());
  EXPECT_EQ(rig.state->writes, (std::vector<bool>{false, true, false}));
  auto active = rig.lines->ScanActive();
  ASSERT_TRUE(active.ok());
  EXPECT_FALSE(active->has_value());

  o.fault_active_low = true;
  Rig low(o);
  ASSERT_TRUE(low.lines->Open().ok());
  ASSERT_TRUE(low.lines->SetFault(true).ok());
  EXPECT_EQ(low.state->writes, (std::vector<bool>{true, false}));
}

TEST(Gpio, NothingConfiguredIsANoOpAndChipErrorsPassThrough) {
  Rig none(GpioOptions{});
  ASSERT_TRUE(none.lines->Open().ok());
  EXPECT_FALSE(none.state->open);  // no line: the chip is not even opened
  EXPECT_EQ(none.lines->EventFd(), -1);
  EXPECT_TRUE(none.Events().empty());
  EXPECT_TRUE(none.lines->SetFault(true).ok());
  EXPECT_TRUE(none.state->writes.empty());

  Rig broken(InputOnly(0));
  broken.state->fail_open = true;
  Status s = broken.lines->Open();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("gpiochip0"), std::string::npos);

  Rig failing(InputOnly(0));
  ASSERT_TRUE(failing.lines->Open().ok());
  failing.state->fail_read = true;
  auto r = failing.lines->ReadEvents();
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("line 3"), std::string::npos);
}

TEST(Gpio, OptionsValidate) {
  std::string error;
  GpioOptions o;
  EXPECT_TRUE(o.IsValid(&error));
  o.scan_active_line = 4;
  o.fault_line = 4;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("same line"), std::string::npos);
  o.fault_line = -1;
  o.debounce_ms = -1;
  EXPECT_FALSE(o.IsValid(&error));
  o.debounce_ms = 20;
  o.chip = "";
  EXPECT_FALSE(o.IsValid(&error));
}

TEST(Gpio, LiveChip) {
  bool any = false;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec))
    any |= e.path().filename().string().rfind("gpiochip", 0) == 0;
  if (!any) GTEST_SKIP() << "no /dev/gpiochip* on this machine";
  // Request line 0 as input on the first chip and read its level; a line
  // held by another consumer is reported as an error naming it.
  GpioOptions o;
  o.scan_active_line = 0;
  auto lines = MakeGpioLines(o);
  Status s = lines->Open();
  if (!s.ok()) {
    EXPECT_NE(s.error().message.find("gpiochip0"), std::string::npos) << s.error().message;
    return;
  }
  EXPECT_GE(lines->EventFd(), 0);
  auto level = lines->ScanActive();
  EXPECT_TRUE(level.ok());
  auto events = lines->ReadEvents();
  EXPECT_TRUE(events.ok());
  lines->Close();
}

}  // namespace
}  // namespace combwatch::drivers
