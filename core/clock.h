// The process's two clocks, in nanoseconds: the one implementation of "now".
//   RealtimeNowNs   CLOCK_REALTIME, since the Unix epoch: what live drivers
//                   stamp an item with when the device gives no time of its
//                   own, what the replay re-times recorded gantry motion onto,
//                   and the time of history rows, jobs and log lines. It can
//                   step (NTP, an operator's date).
//   MonotonicNowNs  CLOCK_MONOTONIC: never steps; receipt times for the
//                   clock-step filters (core/scan/clock_steps.h), timeouts.
#pragma once

#include <time.h>

#include <cstdint>

namespace combwatch {

inline int64_t RealtimeNowNs() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

inline int64_t MonotonicNowNs() {
  timespec ts{};
  ::clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace combwatch
