#include "drivers/gpio/gpio_lines.h"

#include <ctime>

#include "core/clock.h"

namespace combwatch::drivers {

bool GpioOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = "gpio: " + what;
    return false;
  };
  if (scan_active_line < -1) return fail("scan_active_line must be a line offset or -1 (none)");
  if (fault_line < -1) return fail("fault_line must be a line offset or -1 (none)");
  if (scan_active_line >= 0 && scan_active_line == fault_line)
    return fail("scan_active_line and fault_line are the same line " + std::to_string(fault_line));
  if (any_line() && chip.empty()) return fail("chip is empty");
  if (debounce_ms < 0 || debounce_ms > 10000) return fail("debounce_ms must be in [0, 10000]");
  if (consumer.empty()) return fail("consumer is empty");
  return true;
}

namespace {

class GpioLogic : public GpioLines {
 public:
  GpioLogic(GpioOptions options, std::unique_ptr<GpioChip> chip, std::function<int64_t()> clock)
      : options_(std::move(options)), chip_(std::move(chip)), clock_(std::move(clock)) {
    if (!clock_) clock_ = RealtimeNowNs;
  }
  ~GpioLogic() override { Close(); }

  Status Open() override {
    Close();
    if (!options_.any_line()) return Status::Ok();
    if (Status s = chip_->Open(options_); !s) return s;
    open_ = true;
    if (options_.fault_line >= 0) {
      if (Status s = SetFault(false); !s) {
        Close();
        return s;
      }
    }
    if (options_.scan_active_line >= 0) {
      auto level = chip_->ReadInput();
      if (!level) {
        Close();
        return level.error();
      }
      reported_ = candidate_ = *level != options_.scan_active_low;
      candidate_since_ns_ = clock_();
    }
    return Status::Ok();
  }

  void Close() override {
    if (open_) chip_->Close();
    open_ = false;
  }

  int EventFd() const override { return open_ && options_.scan_active_line >= 0 ? chip_->InputEventFd() : -1; }

  Result<std::vector<ScanControlEvent>> ReadEvents() override {
    std::vector<ScanControlEvent> events;
    if (!open_ || options_.scan_active_line < 0) return events;
    auto edges = chip_->ReadEdges();
    if (!edges) return edges.error();
    for (const GpioEdge& e : *edges) {
      Settle(e.timestamp_ns, &events);
      const bool level = e.rising != options_.scan_active_low;
      if (level != candidate_) {
        candidate_ = level;
        candidate_since_ns_ = e.timestamp_ns;
      }
      if (options_.debounce_ms == 0) Settle(e.timestamp_ns, &events);
    }
    Settle(clock_(), &events);
    return events;
  }

  Result<std::optional<bool>> ScanActive() override {
    if (!open_ || options_.scan_active_line < 0) return std::optional<bool>();
    auto level = chip_->ReadInput();
    if (!level) return level.error();
    return std::optional<bool>(*level != options_.scan_active_low);
  }

  Status SetFault(bool fault) override {
    if (!open_ || options_.fault_line < 0) return Status::Ok();
    return chip_->WriteOutput(fault != options_.fault_active_low);
  }

  std::optional<int64_t> PendingUntil() const {
    if (!open_ || candidate_ == reported_) return std::nullopt;
    return candidate_since_ns_ + Debounce();
  }

 private:
  int64_t Debounce() const { return static_cast<int64_t>(options_.debounce_ms) * 1000000; }

  // Reports the candidate level once it has held for the debounce time at `now_ns`.
  void Settle(int64_t now_ns, std::vector<ScanControlEvent>* events) {
    if (candidate_ == reported_ || now_ns - candidate_since_ns_ < Debounce()) return;
    ScanControlEvent e;
    e.kind = candidate_ ? ScanControlEvent::Kind::kStart : ScanControlEvent::Kind::kStop;
    e.timestamp_ns = candidate_since_ns_;
    events->push_back(e);
    reported_ = candidate_;
  }

  GpioOptions options_;
  std::unique_ptr<GpioChip> chip_;
  std::function<int64_t()> clock_;
  bool open_ = false;
  bool reported_ = false;   // the last level reported (or read at Open)
  bool candidate_ = false;  // the level after the last edge
  int64_t candidate_since_ns_ = 0;
};

}  // namespace

std::unique_ptr<GpioLines> MakeGpioLines(const GpioOptions& options, std::unique_ptr<GpioChip> chip,
                                         std::function<int64_t()> clock_realtime_ns) {
  if (!chip) chip = MakeLibgpiodChip();
  return std::make_unique<GpioLogic>(options, std::move(chip), std::move(clock_realtime_ns));
}

std::optional<int64_t> PendingUntilNs(const GpioLines& lines) {
  if (const auto* logic = dynamic_cast<const GpioLogic*>(&lines)) return logic->PendingUntil();
  return std::nullopt;
}

}  // namespace combwatch::drivers
