// The interfaces every acquisition driver implements (ARCHITECTURE.md, layer 3).
// The daemon owns the threads: it calls a FrameSource from its acquisition
// thread and polls PositionSource / GpioLines fds from its main loop. Drivers
// turn device traffic into core value types and never log or exit: faults come
// back as values (Error = the device is lost, reopen with backoff; nullopt or
// a counted statistic = a transient problem, carry on).
#pragma once

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/result.h"
#include "core/scan/can.h"
#include "core/scan/scan.h"

namespace combwatch::drivers {

// One camera frame. image is CV_8UC1 or CV_16UC1 and owns its pixels.
struct CameraFrame {
  cv::Mat image;
  cv::Mat heatmap;           // CV_8UC1 or empty: only the replay driver fills it (recorded heatmaps/)
  int64_t timestamp_ns = 0;  // on the positions' clock (system time for live drivers)
  uint64_t frame_id = 0;     // the device's counter (gaps reveal frames lost before us)
};

struct CameraStats {
  int64_t frames = 0;           // delivered by Grab
  int64_t timeouts = 0;         // Grab returned nothing in time
  int64_t incomplete = 0;       // buffers with missing packets / bad status, dropped by the driver
  int64_t wrong_format = 0;     // size or pixel format other than configured, dropped
  int64_t missing_packets = 0;  // GigE Vision stream statistics where available
  int64_t resent_packets = 0;
  int64_t reconnects = 0;       // successful Open() after the first
  // Added with the drivers: stream statistics where the device library has
  // them (Aravis: arv_stream_get_statistics), and unreadable recorded frames.
  int64_t stream_completed = 0;
  int64_t stream_failures = 0;
  int64_t stream_underruns = 0;
  int64_t unreadable = 0;       // replay: frame files that could not be read, skipped
};

class FrameSource {
 public:
  virtual ~FrameSource() = default;
  virtual std::string Name() const = 0;  // "aravis", "v4l2", "replay"
  // Opens (or reopens after an Error from Grab) the device and starts acquisition.
  virtual Status Open() = 0;
  virtual void Close() = 0;
  // Waits up to timeout_ms for the next frame. nullopt: nothing usable in
  // time (timeout or a dropped buffer, counted in Stats). Error: the device
  // is lost (control-lost, unplugged); the caller closes and reopens with backoff.
  virtual Result<std::optional<CameraFrame>> Grab(int timeout_ms) = 0;
  virtual CameraStats Stats() const = 0;
  // Replay only: true once every frame of every scan has been delivered.
  virtual bool Exhausted() const { return false; }
};

// A position report, decoded from CAN (or replayed).
struct PositionReport {
  int64_t timestamp_ns = 0;  // kernel receive timestamp (SO_TIMESTAMP) or the recorded one
  double x_mm = 0, y_mm = 0;
};

// Start or stop of a scan, from the ScanControl CAN message, the GPIO
// scan-active line or the replay driver (one scan per directory).
struct ScanControlEvent {
  enum class Kind { kStart, kStop } kind = Kind::kStart;
  int64_t timestamp_ns = 0;
  int64_t scan_number = -1;          // from ScanControl; -1 when the source has none
  std::optional<ScanMeta> meta;      // replay: the recorded scan.json (robot, side, sizes, mm_to_px)
  // Where the event falls in its PositionBatch (a batch may hold the end of
  // one scan and the start of the next): after reports[0, report_index) and
  // candump_lines[0, line_index), before the rest. Unused for GPIO events.
  size_t report_index = 0, line_index = 0;
};

struct CanStats {
  int64_t frames = 0;            // every CAN frame read
  int64_t position_reports = 0;  // decoded as positions
  int64_t control_messages = 0;  // decoded as ScanControl
  int64_t overflow_drops = 0;    // SO_RXQ_OVFL: frames the kernel dropped
  std::map<std::string, int64_t> errors_by_class;  // "bus_off", "controller", "protocol", "ack", ... (CAN_ERR_*)
};

// Everything a PositionSource produced since the last Read.
// A CAN error frame, decoded: what health acts on (a bus-off), without
// reading candump text back.
struct CanErrorEvent {
  int64_t timestamp_ns = 0;
  uint32_t classes = 0;  // the error-class bits of linux/can/error.h; CanErrorClasses() names them
};

struct PositionBatch {
  std::vector<PositionReport> reports;
  std::vector<ScanControlEvent> control;
  std::vector<std::string> candump_lines;  // raw traffic for can.log (candump -l format, no newline)
  std::vector<CanErrorEvent> can_errors;   // the error frames among those lines, in order
};

class PositionSource {
 public:
  virtual ~PositionSource() = default;
  virtual std::string Name() const = 0;  // "socketcan", "replay"
  virtual Status Open() = 0;
  virtual void Close() = 0;
  // Readable when Read has data; -1 when the source has no fd (the caller
  // then calls Read on its loop timer).
  virtual int Fd() const = 0;
  // Non-blocking: drains what is available into *batch (appending).
  virtual Status Read(PositionBatch* batch) = 0;
  virtual CanStats Stats() const = 0;
  // Replay only: true once everything has been delivered.
  virtual bool Exhausted() const { return false; }
};

// Optional GPIO: a scan-active input line and a fault output line.
class GpioLines {
 public:
  virtual ~GpioLines() = default;
  virtual Status Open() = 0;
  virtual void Close() = 0;
  // Event fd of the scan-active line (-1 when not configured).
  virtual int EventFd() const = 0;
  // Non-blocking: edge events since the last call, as start (rising/active) / stop.
  virtual Result<std::vector<ScanControlEvent>> ReadEvents() = 0;
  // Current level of the scan-active line, if configured.
  virtual Result<std::optional<bool>> ScanActive() = 0;
  // Drives the fault line (no-op when not configured).
  virtual Status SetFault(bool fault) = 0;
};

}  // namespace combwatch::drivers
