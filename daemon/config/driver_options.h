// The configuration as the drivers take it: one builder per driver, so that
// every key of [camera], [positions], [gpio] and [replay] reaches its driver
// in one place that a test can read back (tests/daemon/driver_options_test.cc)
// and the daemon only opens what these return. Each builder also runs the
// driver's own IsValid, so a range the config accepts but the driver refuses
// is an error naming the section.
#pragma once

#include <string>

#include "core/result.h"
#include "daemon/config/config.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/gpio/gpio_lines.h"
#include "drivers/replay/replay.h"
#include "drivers/socketcan/socketcan_positions.h"
#include "drivers/v4l2/v4l2_camera.h"

namespace combwatch::daemon {

Result<drivers::AravisOptions> AravisOptionsFrom(const CameraSection& camera);
Result<drivers::V4l2Options> V4l2OptionsFrom(const CameraSection& camera);
Result<drivers::SocketCanOptions> SocketCanOptionsFrom(const PositionsSection& positions);
// nullopt-like: an options struct with chip empty when no GPIO line is configured.
Result<drivers::GpioOptions> GpioOptionsFrom(const GpioSection& gpio);
bool GpioConfigured(const GpioSection& gpio);
// The replay of [replay] (and --replay); `faults` and `gap_ms` come from the
// command line; positions_only when the camera is a live one.
drivers::ReplayOptions ReplayOptionsFrom(const DaemonConfig& config, const drivers::ReplayFaults& faults, int gap_ms);

}  // namespace combwatch::daemon
