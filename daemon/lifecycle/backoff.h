// When to try a lost or unopened source again: at once, then after 0.5 s,
// 1 s, 2 s, ... up to 30 s between tries; a success starts over. The one
// reconnect rule of the daemon's camera and position sources.
#pragma once

#include <algorithm>
#include <chrono>

namespace combwatch::daemon {

class Backoff {
 public:
  using Clock = std::chrono::steady_clock;

  explicit Backoff(std::chrono::milliseconds first = std::chrono::milliseconds(500),
                   std::chrono::milliseconds most = std::chrono::milliseconds(30000))
      : first_(first), most_(most), wait_(first) {}

  bool Due(Clock::time_point now) const { return now >= next_; }
  // An open that failed: the next try after the current wait, which doubles.
  void Failed(Clock::time_point now) {
    next_ = now + wait_;
    wait_ = std::min(wait_ * 2, most_);
  }
  // An open that worked: the next failure waits `first` again.
  void Succeeded() { wait_ = first_; }
  // An open source that failed while reading: reopen after the current wait.
  void Lost(Clock::time_point now) { next_ = now + wait_; }
  std::chrono::milliseconds wait() const { return wait_; }

 private:
  std::chrono::milliseconds first_, most_, wait_;
  Clock::time_point next_{};
};

}  // namespace combwatch::daemon
