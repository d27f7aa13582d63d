// ClockStepFilter: keeps one stream of timestamps (a scan's frames, or its
// position reports) on one continuous timeline across steps of the clock
// that stamped them.
//
// Live frames and CAN reports are stamped on the host's wall clock
// (CLOCK_REALTIME: SO_TIMESTAMP, the camera library's system timestamp), and
// the wall clock steps when NTP or an operator sets it. A backward step would
// make every later item look older than the last one (refused as not
// increasing: frames lost); a forward step would stretch the interpolation of
// positions across the jump. The scan format wants one timeline per scan, so
// the recorder removes steps before it writes anything.
//
// A step is seen against a clock that never steps: the receiving side passes,
// with each item, the monotonic time at which it received it. The item's
// offset `timestamp - rate * received` stays constant while the stamping
// clock runs (delivery latency only lowers it, by the item's delay), so:
//  - the reference offset is the largest (least delayed) offset among the
//    items received in the last `window_ns`;
//  - forward step: an offset above the reference by more than `threshold_ns`
//    (no delay can raise an offset);
//  - backward step: an offset below the reference by more than
//    `threshold_ns` *and* a timestamp that does not increase on the timeline
//    (a delayed item keeps its increasing timestamp; that guard keeps a
//    stalled reader from looking like a step).
// The step's size is the offset change; every later item is shifted by the
// steps seen so far. That first measure errs by the detecting item's delay
// beyond the least delayed reference item; for window_ns / 10 after a step,
// a less delayed item refines it (as far as the timeline stays increasing),
// so the removal converges to the least delayed item's measure, as the
// reference before the step was.
//
// `rate` is item-clock seconds per receiving-clock second: 1 for live
// sources, the speed for a paced replay; 0 turns the filter off (a replay as
// fast as possible has receipt times that mean nothing), and Map then returns
// timestamps unchanged.
//
// Not thread-safe; one filter per stream per scan.
#pragma once

#include <climits>
#include <cstdint>
#include <deque>
#include <optional>
#include <string>

namespace combwatch {

struct ClockStepOptions {
  double rate = 1.0;                   // item ns per received ns; 0 = off
  int64_t threshold_ns = 250'000'000;  // offset change that counts as a step (NTP steps from 128 ms)
  int64_t window_ns = 10'000'000'000;  // receipt time the reference offset looks back over

  bool enabled() const { return rate > 0; }
  bool IsValid(std::string* error) const;
};

struct ClockStep {
  int64_t timestamp_ns = 0;  // the first stepped item's timestamp, as stamped
  int64_t step_ns = 0;       // the step: positive when the clock jumped forward
};

class ClockStepFilter {
 public:
  explicit ClockStepFilter(ClockStepOptions options = {});

  // The item's timestamp on the continuous timeline. `received_ns`: the
  // monotonic receipt time; receipt times must not decrease. When this item
  // shows a step, *step (if given) receives it; otherwise it is reset.
  int64_t Map(int64_t timestamp_ns, int64_t received_ns, std::optional<ClockStep>* step = nullptr);

  // Sum of the steps removed so far (timeline = timestamp - this).
  int64_t removed_ns() const { return removed_ns_; }

 private:
  struct Sample {
    int64_t received_ns;
    int64_t offset_ns;  // on the timeline
  };
  ClockStepOptions options_;
  std::deque<Sample> window_;  // offsets decreasing from front to back: the front is the maximum
  std::optional<int64_t> first_received_ns_;
  std::optional<int64_t> last_mapped_ns_;
  int64_t removed_ns_ = 0;
  int64_t settle_until_ns_ = INT64_MIN;  // receipt time up to which a fresh step's size is refined
};

}  // namespace combwatch
