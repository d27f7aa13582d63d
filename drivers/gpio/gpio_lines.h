// GPIO through libgpiod 1.6: an optional scan-active input line and an
// optional fault output line, both on one chip.
//
// The logic (GpioLogic) is separate from the chip access (GpioChip), so it is
// tested with a fake chip:
//  - levels are logical: a line configured active-low reads true when low;
//  - scan-active edges are debounced: a new level counts once it has held for
//    `debounce_ms` (measured on the edge events' timestamps and, for the last
//    edge, on the clock at ReadEvents time), so the caller must also call
//    ReadEvents from its loop timer while PendingUntilNs() is set;
//  - a debounced change true -> kStart, false -> kStop, stamped with the time
//    of the edge that started the stable level; no event for a level equal to
//    the last reported one (the first report is the level read at Open);
//  - SetFault drives the fault line (logical true = fault); no-op when absent.
// The libgpiod chip requests lines with consumer `consumer`, the input with
// both-edge events (its event fd is EventFd()), the output initially inactive.
#pragma once

#include <cstdint>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/result.h"
#include "drivers/sources.h"

namespace combwatch::drivers {

struct GpioOptions {
  std::string chip = "gpiochip0";    // name or /dev path
  int scan_active_line = -1;         // line offset; -1 = not used
  bool scan_active_low = false;
  int debounce_ms = 20;              // 0 = every edge counts
  int fault_line = -1;               // line offset; -1 = not used
  bool fault_active_low = false;
  std::string consumer = "combwatchd";

  bool IsValid(std::string* error) const;
  bool any_line() const { return scan_active_line >= 0 || fault_line >= 0; }
};

// One raw edge of the input line, as the chip reports it.
struct GpioEdge {
  bool rising = false;        // physical level after the edge is high
  int64_t timestamp_ns = 0;   // CLOCK_REALTIME
};

// The chip layer: physical levels, no active-low, no debounce.
class GpioChip {
 public:
  virtual ~GpioChip() = default;
  virtual Status Open(const GpioOptions& options) = 0;  // requests the configured lines
  virtual void Close() = 0;
  virtual int InputEventFd() const = 0;                 // -1 without input line
  virtual Result<std::vector<GpioEdge>> ReadEdges() = 0; // non-blocking
  virtual Result<bool> ReadInput() = 0;                 // physical level
  virtual Status WriteOutput(bool high) = 0;            // physical level
};

std::unique_ptr<GpioChip> MakeLibgpiodChip();

// GpioLines over a chip layer (the libgpiod one by default).
std::unique_ptr<GpioLines> MakeGpioLines(const GpioOptions& options,
                                         std::unique_ptr<GpioChip> chip = nullptr,
                                         std::function<int64_t()> clock_realtime_ns = nullptr);

// The debounce deadline of a GpioLines made here: set while an edge waits
// for `debounce_ms` to pass (call ReadEvents again at or after it).
std::optional<int64_t> PendingUntilNs(const GpioLines& lines);

}  // namespace combwatch::drivers
