#include "core/scan/clock_steps.h"

#include <algorithm>
#include <cmath>

namespace combwatch {

bool ClockStepOptions::IsValid(std::string* error) const {
  auto fail = [&](const char* what) {
    if (error) *error = what;
    return false;
  };
  if (!(rate >= 0) || rate > 1e6) return fail("clock steps: rate must be 0 (off) or in (0, 1e6]");
  if (threshold_ns < 1'000'000) return fail("clock steps: threshold must be at least 1 ms");
  if (window_ns < 1) return fail("clock steps: window must be positive");
  return true;
}

ClockStepFilter::ClockStepFilter(ClockStepOptions options) : options_(options) {}

int64_t ClockStepFilter::Map(int64_t timestamp_ns, int64_t received_ns, std::optional<ClockStep>* step) {
  if (step) step->reset();
  if (!options_.enabled()) return timestamp_ns;
  if (!first_received_ns_) first_received_ns_ = received_ns;
  // Receipt time on the item clock's scale, from the first receipt (small
  // numbers keep the double exact for a scan's length).
  const int64_t elapsed = received_ns - *first_received_ns_;
  const int64_t scaled =
      options_.rate == 1.0 ? elapsed : static_cast<int64_t>(std::llround(options_.rate * static_cast<double>(elapsed)));
  int64_t offset = timestamp_ns - removed_ns_ - scaled;

  // Forget references older than the window, but keep the newest one: a step
  // during a long pause of the stream must still show against something.
  while (window_.size() > 1 && window_.front().received_ns < received_ns - options_.window_ns) window_.pop_front();
  if (!window_.empty()) {
    const int64_t change = offset - window_.front().offset_ns;
    const bool forward = change > options_.threshold_ns;
    const bool backward = change < -options_.threshold_ns && last_mapped_ns_ &&
                          timestamp_ns - removed_ns_ <= *last_mapped_ns_;
    if (forward || backward) {
      removed_ns_ += change;
      offset -= change;
      window_.clear();
      settle_until_ns_ = received_ns + options_.window_ns / 10;
      if (step) *step = ClockStep{timestamp_ns, change};
    } else if (change > 0 && received_ns <= settle_until_ns_) {
      // Shortly after a step, a less delayed item than the one that showed
      // it measures the step better: take the difference into the removal,
      // as far as the timeline stays increasing.
      const int64_t room = last_mapped_ns_ ? timestamp_ns - removed_ns_ - *last_mapped_ns_ - 1 : change;
      const int64_t refine = std::clamp<int64_t>(change, 0, std::max<int64_t>(room, 0));
      removed_ns_ += refine;
      offset -= refine;
    }
  }
  // Monotonic deque: the front stays the window's largest offset.
  while (!window_.empty() && window_.back().offset_ns <= offset) window_.pop_back();
  window_.push_back({received_ns, offset});
  const int64_t mapped = timestamp_ns - removed_ns_;
  last_mapped_ns_ = mapped;
  return mapped;
}

}  // namespace combwatch
