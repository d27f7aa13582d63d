// AravisCamera: a FrameSource over an Aravis 0.8 device (GigE Vision, USB3
// Vision, or Aravis's in-process "Fake" interface for tests).
//
// Open() connects to `device_id` (empty = the first device found), applies
// the options in a fixed order (pixel format, region, exposure, gain,
// trigger; for GigE: packet size, socket buffer AUTO, packet socket disabled
// when `use_packet_socket` is false or opening the stream with it fails),
// pushes `n_buffers` buffers and starts acquisition. Grab() pops one buffer:
//  - ARV_BUFFER_STATUS_SUCCESS of the configured size/format -> a frame whose
//    image owns a copy of the pixels; timestamp_ns is the buffer's system
//    timestamp (host receive time, CLOCK_REALTIME), frame_id the device's;
//  - no buffer in time -> nullopt, `timeouts` counted;
//  - any other status (missing packets, aborted, size mismatch) -> the buffer
//    is requeued, `incomplete` / `wrong_format` counted, nullopt;
//  - the device's "control-lost" signal fired (it may fire on an Aravis
//    thread; the handler only sets an atomic flag, so no glib main loop is
//    needed) -> Error; the caller Close()s and Open()s again with backoff.
// Software trigger mode issues one TriggerSoftware command per Grab.
// Stream statistics (completed / failures / underruns; for GigE resent and
// missing packets) are accumulated across reopenings in Stats().
// One thread calls Open/Grab/Close; Stats() may be called from any thread.
#pragma once

#include <memory>
#include <string>

#include "core/result.h"
#include "drivers/sources.h"

namespace combwatch::drivers {

struct AravisOptions {
  enum class PixelFormat { kMono8, kMono16 };
  enum class TriggerMode { kFreeRun, kSoftware, kHardware };

  std::string device_id;                     // empty = the first device; "Fake_1" for the Fake interface
  PixelFormat pixel_format = PixelFormat::kMono8;
  // Region of interest in sensor pixels; width/height 0 = the full sensor.
  int region_x = 0, region_y = 0, region_width = 0, region_height = 0;
  double exposure_us = 10000;                // <= 0: leave the device's setting
  double gain_db = -1;                       // < 0: leave the device's setting
  double frame_rate_hz = 0;                  // free-run only; 0: leave the device's setting
  TriggerMode trigger = TriggerMode::kFreeRun;
  std::string trigger_source = "Line1";      // hardware trigger input line
  // GigE Vision only. 0 = negotiate the largest packet that gets through
  // (arv_camera_gv_auto_packet_size); otherwise set this size in bytes.
  int packet_size_bytes = 0;
  bool use_packet_socket = true;             // retried without it when stream creation fails
  // GigE Vision only: the stream socket's receive buffer, bytes. 0 = Aravis's
  // automatic size (the payload); more rides out scheduling hiccups.
  int socket_buffer_bytes = 0;
  bool packet_resend = true;
  int n_buffers = 8;

  bool IsValid(std::string* error) const;
};

std::unique_ptr<FrameSource> MakeAravisCamera(const AravisOptions& options);

// Tests and `--sim` runs: enables Aravis's in-process Fake interface (device
// "Fake_1"), optionally with a GenICam XML of one's own (empty = Aravis's
// built-in arv-fake-camera.xml). Process-wide (Aravis keeps it globally):
// call once before the first Open.
void EnableAravisFakeInterface(const std::string& genicam_xml_file = "");

const char* ToString(AravisOptions::PixelFormat format);
const char* ToString(AravisOptions::TriggerMode mode);
// "mono8" / "mono16", "free-run" / "software" / "hardware"; false when unknown.
bool ParsePixelFormat(const std::string& text, AravisOptions::PixelFormat* format);
bool ParseTriggerMode(const std::string& text, AravisOptions::TriggerMode* mode);

}  // namespace combwatch::drivers
