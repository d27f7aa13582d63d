// AravisCamera without hardware, twice: in-process through Aravis's Fake
// interface ("Fake_1"), and over real GigE Vision on loopback against
// Debian's arv-fake-gv-camera-0.8, which the test starts and kills by pid.
#include "drivers/aravis/aravis_camera.h"

#include <gtest/gtest.h>

#include <chrono>
#include <filesystem>
#include <thread>

#include "tests/support/fake_gv_camera.h"

namespace combwatch::drivers {
namespace {

int64_t NowNs() {
  return std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::system_clock::now().time_since_epoch())
      .count();
}

// Grabs until `n` frames arrived or `max_calls` Grab calls were made.
std::vector<CameraFrame> GrabFrames(FrameSource& camera, int n, int max_calls = 200, int timeout_ms = 200) {
  std::vector<CameraFrame> frames;
  for (int i = 0; i < max_calls && static_cast<int>(frames.size()) < n; ++i) {
    auto r = camera.Grab(timeout_ms);
    EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
    if (!r.ok()) break;
    if (r->has_value()) frames.push_back(std::move(**r));
  }
  return frames;
}

class AravisFake : public ::testing::Test {
 protected:
  static void SetUpTestSuite() { EnableAravisFakeInterface(); }
  static AravisOptions Fake() {
    AravisOptions o;
    o.device_id = "Fake_1";
    o.exposure_us = 2000;
    o.frame_rate_hz = 100;
    o.n_buffers = 4;
    return o;
  }
};

TEST_F(AravisFake, FreeRunMono8RegionDeliversOwnedFramesWithIncreasingIds) {
  AravisOptions o = Fake();
  o.region_x = 8;
  o.region_y = 4;
  o.region_width = 64;
  o.region_height = 48;
  auto camera = MakeAravisCamera(o);
  EXPECT_EQ(camera->Name(), "aravis");
  Status s = camera->Open();
  ASSERT_TRUE(s.ok()) << s.error().message;
  const int64_t before = NowNs();
  auto frames = GrabFrames(*camera, 3);
  ASSERT_EQ(frames.size(), 3u);
  for (size_t i = 0; i < frames.size(); ++i) {
    EXPECT_EQ(frames[i].image.type(), CV_8UC1);
    EXPECT_EQ(frames[i].image.cols, 64);
    EXPECT_EQ(frames[i].image.rows, 48);
    EXPECT_TRUE(frames[i].heatmap.empty());
    EXPECT_GT(frames[i].timestamp_ns, before - 2000000000LL);  // host receive time, system clock
    EXPECT_LT(frames[i].timestamp_ns, NowNs() + 1000000000LL);
    if (i) {
      EXPECT_GT(frames[i].frame_id, frames[i - 1].frame_id);
    }
  }
  // The fake draws a diagonal gradient: not a constant image.
  double lo, hi;
  cv::minMaxLoc(frames[0].image, &lo, &hi);
  EXPECT_LT(lo, hi);
  const CameraStats stats = camera->Stats();
  EXPECT_EQ(stats.frames, 3);
  EXPECT_GE(stats.stream_completed, 3);
  EXPECT_EQ(stats.reconnects, 0);
  camera->Close();
}

TEST_F(AravisFake, Mono16AndReopenCountsAReconnectAndKeepsStreamTotals) {
  AravisOptions o = Fake();
  o.pixel_format = AravisOptions::PixelFormat::kMono16;
  o.region_width = 32;
  o.region_height = 16;
  auto camera = MakeAravisCamera(o);
  Status s = camera->Open();
  ASSERT_TRUE(s.ok()) << s.error().message;
  auto frames = GrabFrames(*camera, 2);
  ASSERT_EQ(frames.size(), 2u);
  EXPECT_EQ(frames[0].image.type(), CV_16UC1);
  const int64_t completed_first = camera->Stats().stream_completed;
  EXPECT_GE(completed_first, 2);
  camera->Close();
  s = camera->Open();
  ASSERT_TRUE(s.ok()) << s.error().message;
  frames = GrabFrames(*camera, 2);
  ASSERT_EQ(frames.size(), 2u);
  const CameraStats stats = camera->Stats();
  EXPECT_EQ(stats.reconnects, 1);
  EXPECT_EQ(stats.frames, 4);
  EXPECT_GE(stats.stream_completed, completed_first + 2);
}

TEST_F(AravisFake, SoftwareTriggerDeliversOneFramePerGrab) {
  AravisOptions o = Fake();
  o.trigger = AravisOptions::TriggerMode::kSoftware;
  o.region_width = 32;
  o.region_height = 32;
  auto camera = MakeAravisCamera(o);
  Status s = camera->Open();
  ASSERT_TRUE(s.ok()) << s.error().message;
  auto frames = GrabFrames(*camera, 3, 20, 500);
  EXPECT_EQ(frames.size(), 3u);
}

TEST_F(AravisFake, UnknownDeviceAndBadOptionsAreErrors) {
  AravisOptions o = Fake();
  o.device_id = "NoSuchCamera_42";
  auto camera = MakeAravisCamera(o);
  Status s = camera->Open();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("NoSuchCamera_42"), std::string::npos) << s.error().message;
  EXPECT_FALSE(camera->Grab(10).ok());

  std::string error;
  AravisOptions bad = Fake();
  bad.region_width = 10;
  EXPECT_FALSE(bad.IsValid(&error));
  bad = Fake();
  bad.packet_size_bytes = 100;
  EXPECT_FALSE(bad.IsValid(&error));
  EXPECT_NE(error.find("packet_size_bytes"), std::string::npos);
  AravisOptions::PixelFormat f;
  AravisOptions::TriggerMode m;
  EXPECT_TRUE(ParsePixelFormat("mono16", &f));
  EXPECT_EQ(f, AravisOptions::PixelFormat::kMono16);
  EXPECT_FALSE(ParsePixelFormat("rgb8", &f));
  EXPECT_TRUE(ParseTriggerMode("hardware", &m));
  EXPECT_STREQ(ToString(m), "hardware");
  EXPECT_FALSE(ParseTriggerMode("sometimes", &m));
}

// ---------------------------------------------------------------------------
// GigE Vision on loopback.

using testing::FakeGvCamera;
using testing::LoopbackLock;
constexpr const char* kFakeGv = testing::kFakeGvCamera;

std::string OwnLoopbackAddress() { return "127.0.0.1"; }

// Opens once the fake has bound its socket (it takes a moment to start).
Status OpenWithin(FrameSource& camera, int ms) {
  const auto until = std::chrono::steady_clock::now() + std::chrono::milliseconds(ms);
  while (!testing::FakeGvCameraListening() && std::chrono::steady_clock::now() < until)
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  Status s = camera.Open();
  while (!s.ok() && std::chrono::steady_clock::now() < until) {
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
    s = camera.Open();
  }
  return s;
}

TEST(AravisGigE, LoopbackStreamStatisticsAndControlLost) {
  if (!std::filesystem::exists(kFakeGv)) GTEST_SKIP() << kFakeGv << " is absent (Debian package aravis-tools)";
  LoopbackLock lock;
  const std::string address = OwnLoopbackAddress();
  auto fake = std::make_unique<FakeGvCamera>(address);
  ASSERT_TRUE(fake->started());
  AravisOptions o;
  o.device_id = address;
  o.exposure_us = 2000;
  o.region_width = 256;
  o.region_height = 128;
  o.packet_size_bytes = 1400;
  o.use_packet_socket = true;  // falls back to UDP sockets without CAP_NET_RAW
  auto camera = MakeAravisCamera(o);
  Status s = OpenWithin(*camera, 5000);
  ASSERT_TRUE(s.ok()) << s.error().message;
  auto frames = GrabFrames(*camera, 5, 100, 500);
  ASSERT_EQ(frames.size(), 5u);
  EXPECT_EQ(frames[0].image.cols, 256);
  EXPECT_EQ(frames[0].image.rows, 128);
  CameraStats stats = camera->Stats();
  EXPECT_GE(stats.stream_completed, 5);
  EXPECT_EQ(stats.stream_failures, 0);

  // The camera vanishes: Grab times out, then control-lost turns into an Error.
  fake->Kill();
  const auto killed = std::chrono::steady_clock::now();
  bool lost = false;
  const auto until = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!lost && std::chrono::steady_clock::now() < until) {
    auto r = camera->Grab(200);
    lost = !r.ok();
    if (lost) {
      EXPECT_NE(r.error().message.find("control lost"), std::string::npos) << r.error().message;
    }
  }
  EXPECT_TRUE(lost) << "no control-lost within 20 s of killing the camera";
  std::printf("control-lost after %.1f s\n",
              std::chrono::duration<double>(std::chrono::steady_clock::now() - killed).count());
  camera->Close();

  // It comes back: the daemon's reopen succeeds and counts a reconnect.
  fake = std::make_unique<FakeGvCamera>(address);
  s = OpenWithin(*camera, 5000);
  ASSERT_TRUE(s.ok()) << s.error().message;
  frames = GrabFrames(*camera, 2, 100, 500);
  EXPECT_EQ(frames.size(), 2u);
  EXPECT_EQ(camera->Stats().reconnects, 1);
  camera->Close();
}

TEST(AravisGigE, LostPacketsAreCountedNotFatal) {
  if (!std::filesystem::exists(kFakeGv)) GTEST_SKIP() << kFakeGv << " is absent (Debian package aravis-tools)";
  LoopbackLock lock;
  const std::string address = OwnLoopbackAddress();
  FakeGvCamera fake(address, /*lost_per_thousand=*/50);
  ASSERT_TRUE(fake.started());
  AravisOptions o;
  o.device_id = address;
  o.exposure_us = 2000;
  o.region_width = 512;
  o.region_height = 256;  // ~100 packets per frame
  o.packet_size_bytes = 1400;
  auto camera = MakeAravisCamera(o);
  Status s = OpenWithin(*camera, 5000);
  ASSERT_TRUE(s.ok()) << s.error().message;
  // 5 % of the packets lost and none resent by the fake: buffers come back
  // incomplete. Every Grab must still succeed (nullopt), with the loss counted.
  for (int i = 0; i < 20; ++i) {
    auto r = camera->Grab(500);
    ASSERT_TRUE(r.ok()) << r.error().message;
  }
  const CameraStats stats = camera->Stats();
  EXPECT_GT(stats.incomplete, 0);
  EXPECT_GT(stats.missing_packets, 0);
  EXPECT_GT(stats.stream_failures, 0);
  EXPECT_EQ(stats.frames + stats.incomplete + stats.timeouts, 20);
  camera->Close();
}

}  // namespace
}  // namespace combwatch::drivers
