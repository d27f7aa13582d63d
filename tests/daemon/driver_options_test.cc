// Every key of [camera], [positions], [gpio] and [replay] reaches its driver:
// the options the daemon opens its drivers with, built from a parsed file.
#include <gtest/gtest.h>

#include "daemon/config/config.h"
#include "daemon/config/driver_options.h"

namespace combwatch::daemon {
namespace {

DaemonConfig Parse(const std::string& text) {
  auto c = ParseDaemonConfig(text, "test.toml");
  EXPECT_TRUE(c.ok()) << (c.ok() ? "" : c.error().message);
  return c.ok() ? *c : DaemonConfig{};
}

TEST(DriverOptions, CameraKeysReachAravis) {
  const DaemonConfig c = Parse(
      "[camera]\ndevice_id = \"Basler-1234\"\npixel_format = \"Mono16\"\nregion = [8, 16, 1280, 720]\n"
      "exposure_us = 2500.0\ngain_db = 3.0\ntrigger = \"line\"\npacket_size = 8192\n"
      "socket_buffer_bytes = 8388608\n");
  auto o = AravisOptionsFrom(c.camera);
  ASSERT_TRUE(o.ok()) << o.error().message;
  EXPECT_EQ(o->device_id, "Basler-1234");
  EXPECT_EQ(o->pixel_format, drivers::AravisOptions::PixelFormat::kMono16);
  EXPECT_EQ(o->region_x, 8);
  EXPECT_EQ(o->region_height, 720);
  EXPECT_DOUBLE_EQ(o->exposure_us, 2500);
  EXPECT_DOUBLE_EQ(o->gain_db, 3);
  EXPECT_EQ(o->trigger, drivers::AravisOptions::TriggerMode::kHardware);
  EXPECT_EQ(o->packet_size_bytes, 8192);
  EXPECT_EQ(o->socket_buffer_bytes, 8388608);
  // The default leaves the buffer to Aravis.
  EXPECT_EQ(AravisOptionsFrom(DaemonConfig{}.camera)->socket_buffer_bytes, 0);
}

TEST(DriverOptions, V4l2Keys) {
  const DaemonConfig c = Parse(
      "[camera]\ndriver = \"v4l2\"\nv4l2_device = \"/dev/video3\"\nv4l2_format = \"Y16\"\npixel_format = \"Mono16\"\n");
  auto o = V4l2OptionsFrom(c.camera);
  ASSERT_TRUE(o.ok()) << o.error().message;
  EXPECT_EQ(o->device, "/dev/video3");
  EXPECT_EQ(o->pixel_format, drivers::V4l2PixelFormat::kY16);
}

TEST(DriverOptions, PositionIdsReachTheCanDecoders) {
  const DaemonConfig c =
      Parse("[positions]\ninterface = \"can1\"\nposition_id = 0x123\ncontrol_id = 0x124\n");
  auto o = SocketCanOptionsFrom(c.positions);
  ASSERT_TRUE(o.ok()) << o.error().message;
  EXPECT_EQ(o->interface, "can1");
  EXPECT_EQ(o->position_id, 0x123u);
  EXPECT_EQ(o->control_id, 0x124u);
  auto d = SocketCanOptionsFrom(DaemonConfig{}.positions);
  ASSERT_TRUE(d.ok());
  EXPECT_EQ(d->position_id, 0x310u);
  EXPECT_EQ(d->control_id, 0x311u);
}

TEST(DriverOptions, GpioLinesOnlyWhenConfigured) {
  EXPECT_FALSE(GpioConfigured(DaemonConfig{}.gpio));
  const DaemonConfig c =
      Parse("[gpio]\nchip = \"gpiochip0\"\nscan_active_line = 17\nactive_low = true\nfault_line = 27\n");
  ASSERT_TRUE(GpioConfigured(c.gpio));
  auto o = GpioOptionsFrom(c.gpio);
  ASSERT_TRUE(o.ok()) << o.error().message;
  EXPECT_EQ(o->chip, "gpiochip0");
  EXPECT_EQ(o->scan_active_line, 17);
  EXPECT_TRUE(o->scan_active_low);
  EXPECT_EQ(o->fault_line, 27);
}

TEST(DriverOptions, ReplayKeys) {
  DaemonConfig c = Parse("[camera]\ndriver = \"replay\"\n[positions]\ndriver = \"replay\"\n"
                         "[replay]\nscans = [\"/data/a\", \"/data/b\"]\nspeed = 2.0\n");
  drivers::ReplayFaults faults;
  faults.drop_frames = {3};
  const drivers::ReplayOptions o = ReplayOptionsFrom(c, faults, 250);
  ASSERT_EQ(o.scan_dirs.size(), 2u);
  EXPECT_EQ(o.scan_dirs[1], "/data/b");
  EXPECT_DOUBLE_EQ(o.speed, 2);
  EXPECT_EQ(o.inter_scan_gap_ms, 250);
  EXPECT_EQ(o.faults.drop_frames, std::vector<int64_t>{3});
  EXPECT_FALSE(o.positions_only);
  EXPECT_TRUE(o.skip_unloadable_scans);
  c.camera.driver = CameraDriver::kAravis;  // a live camera with recorded gantry motion
  EXPECT_TRUE(ReplayOptionsFrom(c, {}, 0).positions_only);
}

}  // namespace
}  // namespace combwatch::daemon
