#include <gtest/gtest.h>
#include <linux/videodev2.h>

#include <filesystem>

#include "drivers/v4l2/v4l2_camera.h"
#include "drivers/v4l2/v4l2_format.h"

namespace combwatch::drivers {
namespace {

TEST(V4l2Format, GreyWithRowPaddingDropsThePadding) {
  // 3x2 GREY with bytesperline 8: padding bytes 0xEE must not leak in.
  const std::vector<uint8_t> buf = {1, 2, 3, 0xEE, 0xEE, 0xEE, 0xEE, 0xEE, 4, 5, 6};
  auto m = ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kGrey, 3, 2, 8);
  ASSERT_TRUE(m.ok()) << m.error().message;
  ASSERT_EQ(m->type(), CV_8UC1);
  ASSERT_EQ(m->cols, 3);
  ASSERT_EQ(m->rows, 2);
  EXPECT_EQ(m->at<uint8_t>(0, 2), 3);
  EXPECT_EQ(m->at<uint8_t>(1, 0), 4);
  EXPECT_EQ(m->at<uint8_t>(1, 2), 6);
}

TEST(V4l2Format, Y16IsLittleEndianSixteenBit) {
  // 2x2 Y16, bytesperline 6 (2 bytes padding per row).
  std::vector<uint8_t> buf = {0x34, 0x12, 0xFF, 0xFF, 0, 0, 0x01, 0x00, 0x00, 0x80};
  auto m = ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kY16, 2, 2, 6);
  ASSERT_TRUE(m.ok()) << m.error().message;
  ASSERT_EQ(m->type(), CV_16UC1);
  EXPECT_EQ(m->at<uint16_t>(0, 0), 0x1234);
  EXPECT_EQ(m->at<uint16_t>(0, 1), 0xFFFF);
  EXPECT_EQ(m->at<uint16_t>(1, 0), 0x0001);
  EXPECT_EQ(m->at<uint16_t>(1, 1), 0x8000);
  // The result owns its pixels: the buffer goes back to the driver.
  buf[0] = 0;
  EXPECT_EQ(m->at<uint16_t>(0, 0), 0x1234);
}

TEST(V4l2Format, ZeroBytesPerLineMeansPacked) {
  const std::vector<uint8_t> buf = {1, 2, 3, 4};
  auto m = ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kGrey, 2, 2, 0);
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->at<uint8_t>(1, 1), 4);
}

TEST(V4l2Format, ShortBuffersAndImpossibleStridesAreErrors) {
  const std::vector<uint8_t> buf(10, 0);
  auto short_buf = ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kY16, 4, 2, 8);
  ASSERT_FALSE(short_buf.ok());
  EXPECT_NE(short_buf.error().message.find("needs 16"), std::string::npos) << short_buf.error().message;
  auto stride = ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kY16, 3, 1, 4);
  ASSERT_FALSE(stride.ok());
  EXPECT_NE(stride.error().message.find("bytesperline"), std::string::npos);
  EXPECT_FALSE(ConvertV4l2Buffer(buf.data(), buf.size(), V4l2PixelFormat::kGrey, 0, 1, 0).ok());
  EXPECT_FALSE(ConvertV4l2Buffer(nullptr, 0, V4l2PixelFormat::kGrey, 1, 1, 0).ok());
}

TEST(V4l2Format, FourCcs) {
  EXPECT_EQ(FourCc(V4l2PixelFormat::kGrey), V4L2_PIX_FMT_GREY);
  EXPECT_EQ(FourCc(V4l2PixelFormat::kY16), V4L2_PIX_FMT_Y16);
  EXPECT_EQ(FourCcToString(V4L2_PIX_FMT_GREY), "GREY");
  EXPECT_EQ(FourCcToString(V4L2_PIX_FMT_Y16), "Y16 ");
}

TEST(V4l2Format, MonotonicTimestampsMoveToTheSystemClock) {
  ClockOffset offset;
  offset.realtime_minus_monotonic_ns = 1700000000000000000LL;
  EXPECT_EQ(V4l2BufferTimeToSystemNs(12, 345678, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, offset, 7),
            1700000000000000000LL + 12345678000LL);
  // Unknown or copied timestamps, or none at all: the receive time.
  EXPECT_EQ(V4l2BufferTimeToSystemNs(12, 0, V4L2_BUF_FLAG_TIMESTAMP_UNKNOWN, offset, 7), 7);
  EXPECT_EQ(V4l2BufferTimeToSystemNs(12, 0, V4L2_BUF_FLAG_TIMESTAMP_COPY, offset, 7), 7);
  EXPECT_EQ(V4l2BufferTimeToSystemNs(0, 0, V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC, offset, 7), 7);
  // The live offset is realtime minus monotonic: positive on any booted machine after 1970.
  const ClockOffset now = ClockOffset::Now();
  EXPECT_GT(now.realtime_minus_monotonic_ns, 0);
}

TEST(V4l2Camera, OptionsValidate) {
  std::string error;
  V4l2Options o;
  EXPECT_TRUE(o.IsValid(&error));
  o.width = 640;
  EXPECT_FALSE(o.IsValid(&error));
  EXPECT_NE(error.find("both"), std::string::npos);
  o.height = 480;
  o.n_buffers = 1;
  EXPECT_FALSE(o.IsValid(&error));
}

TEST(V4l2Camera, MissingDeviceIsAnErrorNamingIt) {
  V4l2Options o;
  o.device = "/dev/video-combwatch-absent";
  auto cam = MakeV4l2Camera(o);
  Status s = cam->Open();
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("/dev/video-combwatch-absent"), std::string::npos);
  auto g = cam->Grab(0);
  EXPECT_FALSE(g.ok());
}

TEST(V4l2Camera, LiveDevice) {
  std::string device;
  std::error_code ec;
  for (const auto& e : std::filesystem::directory_iterator("/dev", ec))
    if (e.path().filename().string().rfind("video", 0) == 0) device = e.path().string();
  if (device.empty()) GTEST_SKIP() << "no /dev/video* on this machine";
  V4l2Options o;
  o.device = device;
  auto cam = MakeV4l2Camera(o);
  Status s = cam->Open();
  if (!s.ok()) GTEST_SKIP() << s.error().message << " (not a GREY streaming capture device)";
  for (int i = 0; i < 3; ++i) {
    auto r = cam->Grab(2000);
    ASSERT_TRUE(r.ok()) << r.error().message;
    if (r->has_value()) {
      EXPECT_EQ((*r)->image.type(), CV_8UC1);
      EXPECT_GT((*r)->timestamp_ns, 0);
    }
  }
  cam->Close();
}

}  // namespace
}  // namespace combwatch::drivers
