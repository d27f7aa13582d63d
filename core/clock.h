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
#include <ctime>
#include <string>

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

// A Unix time in ns as UTC text, strftime's `format` ("%Y-%m-%d %H:%M"):
// the one formatter of dates in names, tables and pages.
inline std::string FormatUtc(int64_t unix_ns, const char* format) {
  const std::time_t seconds = static_cast<std::time_t>(unix_ns / 1000000000);
  std::tm utc{};
  ::gmtime_r(&seconds, &utc);
  char buf[64];
  const size_t n = std::strftime(buf, sizeof buf, format, &utc);
  return std::string(buf, n);
}

}  // namespace combwatch
