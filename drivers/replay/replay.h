// Replay: the simulated driver. Plays recorded scan directories
// (combwatch-scan/1) through a FrameSource and a PositionSource that share
// one replay object, so that the two stay consistent:
//  - one scan per directory, in the given order; the PositionSource delivers
//    a kStart event carrying the recorded ScanMeta before the scan's first
//    report and a kStop after its last report, and only once the camera has
//    skipped the scan's last frame or, having returned it, called Grab again
//    (so the consumer has handled that frame before it can see the stop);
//  - a frame is released only once the PositionSource has delivered the
//    scan's kStart and the first report at or after the frame's timestamp
//    (or all of the scan's reports), i.e. the reports that bracket it;
//  - frames and reports carry their recorded timestamps; a frame carries its
//    recorded heatmap when the scan has heatmaps/ (empty if that one fails);
//    can.log lines are delivered as candump_lines with the reports;
//  - speed 0 releases everything as fast as the consumers take it; speed s >
//    0 paces each scan at recorded time / s (s = 1 is real time, 2 twice as
//    fast) from the moment its kStart is delivered; at any speed, scans
//    follow each other after `inter_scan_gap_ms`.
// A frame whose image cannot be read is counted (CameraStats::unreadable)
// and skipped; the replay never stops on data. The PositionSource's Fd() is
// an eventfd, readable when Read has something to deliver.
// Positions only (`positions_only`): a live camera supplies the frames and
// the camera face is not used. Each scan's kStop then does not wait for a
// camera, and every delivered timestamp is re-timed onto the wall clock
// (CLOCK_REALTIME) from the moment its kStart is delivered, at the pace:
// delivered = wall time at kStart + (recorded - scan start) / speed, so live
// frames fall between the reports. Needs speed > 0.
// Fault injection (ReplayFaults) perturbs what the consumers see, for the
// reliability tests. Grab and Read may be called from different threads.
#pragma once

#include <cstdint>
#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "core/result.h"
#include "core/scan/scan.h"
#include "drivers/sources.h"

namespace combwatch::drivers {

// Frame numbers k count delivered-or-dropped frames from 0 across the whole
// replay (they are also the frames' frame_id); report numbers likewise count
// every report across the replay.
struct ReplayFaults {
  std::vector<int64_t> drop_frames;        // frame k is never delivered (a frame_id gap)
  std::vector<int64_t> wrong_size_frames;  // frame k is delivered at half width and height
  struct Disconnect {
    int64_t before_frame = 0;  // before frame k is delivered...
    int grab_errors = 1;       // ...this many Grab calls return Error (no frame is lost)
  };
  std::vector<Disconnect> disconnects;
  struct ReportRange {
    int64_t first = 0;  // report numbers [first, first + count)
    int64_t count = 0;
  };
  std::vector<ReportRange> position_gaps;      // these reports are never delivered
  std::vector<int64_t> duplicate_timestamps;   // report k carries report k-1's timestamp
  std::vector<int64_t> out_of_order;           // reports k and k+1 are delivered swapped
  // A step of the host clock: from frame k's recorded time on (to the end of
  // the replay) the chosen clocks read step_ms later (earlier when
  // negative). Only the delivered timestamps change: the pace still follows
  // the recorded ones, so receipt times are what a live step would give.
  struct ClockJump {
    int64_t at_frame = 0;
    int64_t step_ms = 0;
    bool frames = true;     // the camera's timestamps
    bool positions = true;  // the reports' and the candump lines'
  };
  std::vector<ClockJump> clock_jumps;
  // CAN error frames, delivered as candump lines just before report k
  // (before the next delivered one when k falls in a gap; after the scan's
  // last report when k is past it) and counted in
  // CanStats::errors_by_class, as the SocketCAN driver counts them. With a
  // position gap from k on this is a bus-off.
  struct CanErrors {
    int64_t before_report = 0;
    std::string error_class = "bus_off";  // a CanErrorClasses name
    int count = 1;
  };
  std::vector<CanErrors> can_errors;

  bool empty() const;
  bool IsValid(std::string* error) const;
};

struct ReplayOptions {
  std::vector<std::filesystem::path> scan_dirs;
  double speed = 0;               // 0 = as fast as possible; else recorded time / speed
  int inter_scan_gap_ms = 0;      // pause between a kStop and the next kStart (any speed)
  bool heatmaps = true;           // deliver recorded heatmaps when present
  bool skip_unloadable_scans = false;  // false: Create fails naming the directory
  int max_items_per_read = 65536;      // reports (and candump lines) per Read; the fd stays readable for the rest
  bool positions_only = false;         // a live camera supplies the frames (see above)
  ImageLimits image_limits;
  ReplayFaults faults;

  bool IsValid(std::string* error) const;
};

struct ReplayStats {
  int64_t scans = 0;                 // loaded
  int64_t scans_skipped = 0;         // unloadable, skip_unloadable_scans
  int64_t frames_unreadable = 0;
  int64_t heatmaps_unreadable = 0;
  int64_t frames_dropped_by_fault = 0;
  int64_t reports_dropped_by_fault = 0;
};

// Reads a faults file (`combwatchd --replay-faults FILE`): a JSON object of
// the fields above, e.g. {"drop_frames": [5], "can_errors": [{"before_report":
// 40, "class": "bus_off"}], "clock_jumps": [{"at_frame": 8, "step_ms": -3000,
// "clocks": "frames"}]}. An unknown key, a value of the wrong type or an
// invalid fault is an error naming the file.
Result<ReplayFaults> LoadReplayFaults(const std::filesystem::path& path);

class Replay {
 public:
  // Loads every scan's metadata, frames.csv and positions (LoadScan); images
  // are read lazily in Grab.
  static Result<std::shared_ptr<Replay>> Create(const ReplayOptions& options);
  virtual ~Replay() = default;
  // The two faces; each keeps the replay alive. Call each once.
  virtual std::unique_ptr<FrameSource> Camera() = 0;
  virtual std::unique_ptr<PositionSource> Positions() = 0;
  virtual ReplayStats Stats() const = 0;
  // Defects LoadScan reported (file:line, prefixed with the scan directory)
  // and directories skipped; for the caller to log once.
  virtual std::vector<std::string> Issues() const = 0;
  virtual const std::vector<Scan>& Scans() const = 0;
};

}  // namespace combwatch::drivers
