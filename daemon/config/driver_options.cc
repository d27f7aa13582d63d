#include "daemon/config/driver_options.h"

#include <string>
#include <utility>

namespace combwatch::daemon {
namespace {

// The driver's own IsValid on what the config gave it, the error naming the section.
template <typename Options>
Result<Options> Checked(Options o, const char* section) {
  std::string why;
  if (!o.IsValid(&why)) return Error{std::string(section) + ": " + why};
  return o;
}

}  // namespace

Result<drivers::AravisOptions> AravisOptionsFrom(const CameraSection& c) {
  drivers::AravisOptions o;
  o.device_id = c.device_id;
  o.pixel_format = c.pixel_format == PixelFormat::kMono16 ? drivers::AravisOptions::PixelFormat::kMono16
                                                          : drivers::AravisOptions::PixelFormat::kMono8;
  o.region_x = c.region.x;
  o.region_y = c.region.y;
  o.region_width = c.region.width;
  o.region_height = c.region.height;
  o.exposure_us = c.exposure_us;
  o.gain_db = c.gain_db;
  o.trigger = c.trigger == TriggerMode::kLine       ? drivers::AravisOptions::TriggerMode::kHardware
              : c.trigger == TriggerMode::kSoftware ? drivers::AravisOptions::TriggerMode::kSoftware
                                                    : drivers::AravisOptions::TriggerMode::kFreeRun;
  o.packet_size_bytes = c.packet_size;
  o.socket_buffer_bytes = c.socket_buffer_bytes;
  return Checked(std::move(o), "camera");
}

Result<drivers::V4l2Options> V4l2OptionsFrom(const CameraSection& c) {
  drivers::V4l2Options o;
  o.device = c.v4l2_device;
  o.pixel_format = c.v4l2_format == "Y16" ? drivers::V4l2PixelFormat::kY16 : drivers::V4l2PixelFormat::kGrey;
  return Checked(std::move(o), "camera");
}

Result<drivers::SocketCanOptions> SocketCanOptionsFrom(const PositionsSection& p) {
  drivers::SocketCanOptions o;
  o.interface = p.interface;
  o.dbc_file = p.dbc_file;
  o.position_id = p.position_id;
  o.control_id = p.control_id;
  return Checked(std::move(o), "positions");
}

bool GpioConfigured(const GpioSection& g) { return !g.chip.empty() && (g.scan_active_line || g.fault_line); }

Result<drivers::GpioOptions> GpioOptionsFrom(const GpioSection& g) {
  drivers::GpioOptions o;
  o.chip = g.chip;
  o.scan_active_line = g.scan_active_line.value_or(-1);
  o.scan_active_low = g.active_low;
  o.fault_line = g.fault_line.value_or(-1);
  return Checked(std::move(o), "gpio");
}

drivers::ReplayOptions ReplayOptionsFrom(const DaemonConfig& c, const drivers::ReplayFaults& faults, int gap_ms) {
  drivers::ReplayOptions o;
  for (const auto& s : c.replay.scans) o.scan_dirs.emplace_back(s);
  o.speed = c.replay.speed;
  o.skip_unloadable_scans = true;  // the daemon never dies on data
  o.faults = faults;
  o.inter_scan_gap_ms = gap_ms;
  o.positions_only = c.camera.driver != CameraDriver::kReplay;  // a live camera with recorded gantry motion
  return o;
}

}  // namespace combwatch::daemon
