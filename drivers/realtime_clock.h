// The wall clock (CLOCK_REALTIME) in nanoseconds since the Unix epoch: what
// live drivers stamp an item with when the device gives no time of its own
// (sources.h: frames and reports share the positions' clock, system time for
// live drivers), and what the replay re-times recorded gantry motion onto.
#pragma once

#include <time.h>

#include <cstdint>

namespace combwatch::drivers {

inline int64_t RealtimeNowNs() {
  timespec ts{};
  ::clock_gettime(CLOCK_REALTIME, &ts);
  return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

}  // namespace combwatch::drivers
