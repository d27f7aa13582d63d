// camera.frame_timeout_ms: when the camera's silence is a fault.
//
// A camera is stalled when, during a scan, no frame has arrived for the
// timeout while the gantry travelled a whole frame's footprint along its row
// (x) and stayed on the row (y): every frame of that stretch was missed (a
// hung GigE stream, a lost trigger line). A silence on its own is not a
// stall:
//  - a serpentine row change moves the gantry in y (it may overrun the row's
//    end in x first: the simulator's 75%-overlap rows overrun by 0.7 of a
//    footprint), and a triggered camera takes no frame meanwhile;
//  - a paused gantry takes none either.
// Travel cannot be faked by a step of the host clock, which only makes a
// silence look longer. The clocks are the recorded ones (frame and report
// timestamps, one timeline), so a replay at any pace judges as live would.
// Single lost frames are not its business: frame-id gaps count them.
// One stall per silence: the watch re-arms at the next frame.
#pragma once

#include <cmath>
#include <cstdint>
#include <cstdio>
#include <optional>
#include <string>

namespace combwatch::daemon {

class FrameStallWatch {
 public:
  struct Stall {
    int64_t silent_ns = 0;     // since the last frame (or the scan's start)
    double row_motion_mm = 0;  // |x| travelled meanwhile

    // "no frame for 2.5 s while the gantry moved 31.2 mm along its row"
    std::string ToString() const {
      char text[96];
      std::snprintf(text, sizeof text, "no frame for %.1f s while the gantry moved %.1f mm along its row",
                    double(silent_ns) * 1e-9, row_motion_mm);
      return text;
    }
  };

  // The geometry of one scan's frames, in gantry millimetres.
  struct Footprint {
    double row_travel_mm = 1.0;  // x travel that should have brought a frame: one footprint width
    double row_change_mm = 1.0;  // y travel that means the gantry left the row
  };
  // width_px / height_px / mm_to_px_xx, _yy: the scan's image size and
  // odometry scale (ScanMeta); row_change_fraction: the share of the image
  // height that starts a new row (RowTracker's rule). An unknown size gives
  // 1 mm.
  static Footprint FootprintOf(int width_px, int height_px, double mm_to_px_xx, double mm_to_px_yy,
                               double row_change_fraction) {
    Footprint f;
    if (width_px > 0 && mm_to_px_xx > 0) f.row_travel_mm = width_px / mm_to_px_xx;
    if (height_px > 0 && mm_to_px_yy > 0 && row_change_fraction > 0)
      f.row_change_mm = row_change_fraction * height_px / mm_to_px_yy;
    return f;
  }

  FrameStallWatch(int timeout_ms, Footprint footprint)
      : timeout_ns_(int64_t(timeout_ms) * 1000000), footprint_(footprint) {}

  void ScanStarted(int64_t t_ns) {
    active_ = armed_ = true;
    since_ns_ = t_ns;
    at_since_ = last_;
  }
  void ScanStopped() { active_ = false; }

  void Frame(int64_t t_ns) {
    since_ns_ = t_ns;
    at_since_ = last_;
    armed_ = true;
  }

  // A position report; a Stall when it shows the camera stalled.
  std::optional<Stall> Report(int64_t t_ns, double x_mm, double y_mm) {
    last_ = Point{x_mm, y_mm};
    if (!at_since_) at_since_ = last_;
    if (!active_ || !armed_) return std::nullopt;
    const int64_t silent = t_ns - since_ns_;
    const double along = std::abs(x_mm - at_since_->x), across = std::abs(y_mm - at_since_->y);
    if (across >= footprint_.row_change_mm) armed_ = false;  // a row change: silent until the next frame is fine
    if (!armed_ || silent <= timeout_ns_ || along < footprint_.row_travel_mm) return std::nullopt;
    armed_ = false;
    return Stall{silent, along};
  }

 private:
  struct Point {
    double x = 0, y = 0;
  };
  int64_t timeout_ns_;
  Footprint footprint_;
  bool active_ = false, armed_ = false;
  int64_t since_ns_ = 0;
  std::optional<Point> last_, at_since_;
};

}  // namespace combwatch::daemon
