// The libgpiod 1.6 (C++ binding) chip layer. libgpiodcxx reports failures as
// exceptions (std::system_error and friends); they are caught here and turned
// into Errors naming the chip and the line.
#include <gpiod.hpp>

#include <ctime>
#include <exception>
#include <optional>

#include "drivers/gpio/gpio_lines.h"
#include "core/clock.h"

namespace combwatch::drivers {
namespace {

class LibgpiodChip : public GpioChip {
 public:
  Status Open(const GpioOptions& options) override {
    Close();
    options_ = options;
    try {
      chip_.open(options.chip, gpiod::chip::OPEN_LOOKUP);
    } catch (const std::exception& e) {
      return Error{"gpio " + options.chip + ": cannot open chip: " + e.what()};
    }
    try {
      if (options.scan_active_line >= 0) {
        input_ = chip_.get_line(static_cast<unsigned>(options.scan_active_line));
        input_.request({options.consumer, gpiod::line_request::EVENT_BOTH_EDGES, 0});
      }
    } catch (const std::exception& e) {
      Close();
      return Error{Where(options.scan_active_line) + "cannot request input with edge events: " + e.what()};
    }
    try {
      if (options.fault_line >= 0) {
        output_ = chip_.get_line(static_cast<unsigned>(options.fault_line));
        output_.request({options.consumer, gpiod::line_request::DIRECTION_OUTPUT, 0},
                        options.fault_active_low ? 1 : 0);
      }
    } catch (const std::exception& e) {
      Close();
      return Error{Where(options.fault_line) + "cannot request output: " + e.what()};
    }
    return Status::Ok();
  }

  void Close() override {
    try {
      if (input_) input_.release();
      if (output_) output_.release();
    } catch (const std::exception&) {
      // Releasing a line of a vanished chip: nothing left to undo.
    }
    input_ = gpiod::line();
    output_ = gpiod::line();
    chip_.reset();
  }

  int InputEventFd() const override {
    try {
      return input_ ? input_.event_get_fd() : -1;
    } catch (const std::exception&) {
      return -1;
    }
  }

  Result<std::vector<GpioEdge>> ReadEdges() override {
    std::vector<GpioEdge> edges;
    if (!input_) return edges;
    try {
      std::vector<gpiod::line_event> raw;
      while (input_.event_wait(std::chrono::nanoseconds(0))) {
        auto batch = input_.event_read_multiple();
        raw.insert(raw.end(), batch.begin(), batch.end());
        if (batch.empty()) break;
      }
      if (raw.empty()) return edges;
      // The kernel's event clock depends on its version (realtime before 5.7,
      // monotonic after): keep the spacing, anchor the last edge at now.
      const int64_t now = RealtimeNowNs();
      const int64_t last = raw.back().timestamp.count();
      for (const auto& e : raw)
        edges.push_back({e.event_type == gpiod::line_event::RISING_EDGE, now - (last - e.timestamp.count())});
    } catch (const std::exception& e) {
      return Error{Where(options_.scan_active_line) + "reading edge events: " + e.what()};
    }
    return edges;
  }

  Result<bool> ReadInput() override {
    try {
      return input_.get_value() != 0;
    } catch (const std::exception& e) {
      return Error{Where(options_.scan_active_line) + "reading the level: " + e.what()};
    }
  }

  Status WriteOutput(bool high) override {
    try {
      output_.set_value(high ? 1 : 0);
    } catch (const std::exception& e) {
      return Error{Where(options_.fault_line) + "setting the level: " + e.what()};
    }
    return Status::Ok();
  }

 private:
  std::string Where(int line) const { return "gpio " + options_.chip + " line " + std::to_string(line) + ": "; }

  GpioOptions options_;
  gpiod::chip chip_;
  gpiod::line input_, output_;
};

}  // namespace

std::unique_ptr<GpioChip> MakeLibgpiodChip() { return std::make_unique<LibgpiodChip>(); }

}  // namespace combwatch::drivers
