#include "drivers/replay/replay.h"

#include <sys/timerfd.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <fstream>
#include <map>
#include <mutex>
#include <set>

#include <opencv2/imgproc.hpp>

#include "core/clock.h"

namespace combwatch::drivers {
namespace fs = std::filesystem;

bool ReplayFaults::empty() const {
  return drop_frames.empty() && wrong_size_frames.empty() && disconnects.empty() && position_gaps.empty() &&
         duplicate_timestamps.empty() && out_of_order.empty() && clock_jumps.empty() && can_errors.empty();
}

bool ReplayFaults::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = "replay faults: " + what;
    return false;
  };
  for (int64_t k : drop_frames)
    if (k < 0) return fail("drop_frames: negative frame number " + std::to_string(k));
  for (int64_t k : wrong_size_frames)
    if (k < 0) return fail("wrong_size_frames: negative frame number " + std::to_string(k));
  for (const auto& d : disconnects) {
    if (d.before_frame < 0) return fail("disconnects: negative frame number " + std::to_string(d.before_frame));
    if (d.grab_errors < 1) return fail("disconnects: grab_errors must be at least 1");
  }
  for (const auto& g : position_gaps)
    if (g.first < 0 || g.count < 1) return fail("position_gaps: need first >= 0 and count >= 1");
  for (int64_t k : duplicate_timestamps)
    if (k < 1) return fail("duplicate_timestamps: report number must be at least 1 (it copies k-1)");
  for (int64_t k : out_of_order)
    if (k < 0) return fail("out_of_order: negative report number " + std::to_string(k));
  for (const auto& j : clock_jumps) {
    if (j.at_frame < 0) return fail("clock_jumps: negative frame number " + std::to_string(j.at_frame));
    if (j.step_ms == 0 || j.step_ms < -86'400'000LL * 365 || j.step_ms > 86'400'000LL * 365)
      return fail("clock_jumps: step_ms must be non-zero and within a year");
    if (!j.frames && !j.positions) return fail("clock_jumps: a jump must step the frames' or the positions' clock");
  }
  for (const auto& e : can_errors) {
    if (e.before_report < 0) return fail("can_errors: negative report number " + std::to_string(e.before_report));
    if (!CanErrorClassBit(e.error_class)) return fail("can_errors: unknown error class \"" + e.error_class + "\"");
    if (e.count < 1 || e.count > 100000) return fail("can_errors: count must be in [1, 100000]");
  }
  return true;
}

bool ReplayOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  if (scan_dirs.empty()) return fail("replay: no scan directory given");
  if (!(speed >= 0) || speed > 1e6) return fail("replay: speed must be 0 (as fast as possible) or in (0, 1e6]");
  if (inter_scan_gap_ms < 0) return fail("replay: inter_scan_gap_ms must not be negative");
  if (max_items_per_read < 1) return fail("replay: max_items_per_read must be at least 1");
  if (positions_only && speed <= 0)
    return fail("replay: positions only (a live camera) needs speed > 0: the reports are re-timed onto the wall clock");
  if (image_limits.max_width < 1 || image_limits.max_height < 1) return fail("replay: image limits must be positive");
  return faults.IsValid(error);
}

namespace {

// One scan, ready to play: reports after the position faults, the report
// count each frame needs, and the scan's time span.
struct PlayScan {
  const Scan* scan = nullptr;
  std::vector<PositionReport> reports;
  std::vector<size_t> reports_needed;  // parallel to scan->frames
  int64_t t0_ns = 0;                   // first timestamp of anything in the scan
  int64_t t_end_ns = 0;                // last timestamp of anything in the scan
  int64_t first_frame_number = 0;      // replay-wide number of the scan's first frame
  bool has_can_log = false;
  // Injected CAN error frames, by the delivered report they precede
  // (reports.size(): after the last), with their (recorded) time: that of
  // the report they were injected before; erased once delivered.
  struct InjectedErrors {
    const ReplayFaults::CanErrors* errors;
    int64_t t_ns;
  };
  std::multimap<size_t, InjectedErrors> errors_before;
};

// A clock jump resolved to where it starts: the scan and recorded time of its frame.
struct ResolvedJump {
  size_t scan = 0;
  int64_t from_ns = 0;
  const ReplayFaults::ClockJump* jump = nullptr;
};

class ReplayImpl : public Replay, public std::enable_shared_from_this<ReplayImpl> {
 public:
  explicit ReplayImpl(ReplayOptions options) : options_(std::move(options)) {}
  ~ReplayImpl() override {
    if (timer_fd_ >= 0) ::close(timer_fd_);
  }

  Status Init();
  std::unique_ptr<FrameSource> Camera() override;
  std::unique_ptr<PositionSource> Positions() override;
  ReplayStats Stats() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return stats_;
  }
  std::vector<std::string> Issues() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return issues_;
  }
  const std::vector<Scan>& Scans() const override { return scans_; }

  // Camera face.
  Status CameraOpen();
  void CameraClose();
  Result<std::optional<CameraFrame>> Grab(int timeout_ms);
  CameraStats CameraStatsNow() const {
    std::lock_guard<std::mutex> lock(mu_);
    return camera_stats_;
  }
  bool CameraExhausted() const {
    std::lock_guard<std::mutex> lock(mu_);
    return cam_scan_ >= play_.size() && returned_last_of_ < 0;
  }

  // Position face.
  Status PositionsOpen();
  void PositionsClose();
  int PositionsFd() const { return timer_fd_; }
  Status Read(PositionBatch* batch);
  CanStats PositionStatsNow() const {
    std::lock_guard<std::mutex> lock(mu_);
    return can_stats_;
  }
  bool PositionsExhausted() const {
    std::lock_guard<std::mutex> lock(mu_);
    return pos_scan_ >= play_.size();
  }

 private:
  // Wall (steady) time at which an item of scan `s` recorded at t_ns is due.
  int64_t DueNs(int64_t t_ns) const {
    if (options_.speed <= 0) return 0;
    return scan_wall_start_ns_ + static_cast<int64_t>(static_cast<double>(t_ns - play_[pos_scan_].t0_ns) /
                                                      options_.speed);
  }
  // Arms the timer fd for steady time `when_ns` (0 = now); -1 disarms.
  void ArmTimer(int64_t when_ns);
  void DrainTimer();
  bool NextCanLine(std::string* line, int64_t* t_ns);
  // What the faulted clocks add to an item of scan `scan` recorded at t_ns.
  int64_t ClockShiftNs(size_t scan, int64_t t_ns, bool positions) const;
  // The delivered timestamp of a position-side item of the current scan
  // recorded at t_ns: re-timed (positions_only) and clock-faulted.
  int64_t DeliveredNs(int64_t t_ns) const;
  // Delivers the injected error frames due before delivered report `index`.
  void DeliverCanErrors(PlayScan& p, size_t index, PositionBatch* batch);

  ReplayOptions options_;
  std::vector<Scan> scans_;
  std::vector<PlayScan> play_;
  std::vector<std::string> issues_;
  std::set<int64_t> drop_frames_, wrong_size_frames_;
  std::map<int64_t, int> disconnects_;  // frame number -> Grab errors left
  std::vector<ResolvedJump> jumps_;
  int timer_fd_ = -1;

  mutable std::mutex mu_;
  std::condition_variable cv_;
  ReplayStats stats_;
  CameraStats camera_stats_;
  CanStats can_stats_;

  // Position side.
  size_t pos_scan_ = 0;
  bool started_ = false;       // kStart of pos_scan_ delivered
  size_t reports_sent_ = 0;    // of pos_scan_
  int64_t scan_wall_start_ns_ = 0;
  int64_t scan_realtime_start_ns_ = 0;  // positions_only: CLOCK_REALTIME at the kStart
  int64_t next_start_ns_ = 0;  // steady time the next kStart may go
  std::ifstream can_log_;
  bool can_log_done_ = true;
  std::string pending_line_;
  int64_t pending_line_ns_ = 0;
  bool have_pending_line_ = false;

  // Camera side.
  size_t cam_scan_ = 0;
  size_t cam_frame_ = 0;       // next frame of cam_scan_
  int64_t next_frame_number_ = 0;
  std::vector<bool> camera_done_;  // per scan: every frame delivered or skipped
  // The scan whose last frame Grab returned; it is done when the camera
  // comes back for the next Grab (the consumer has handled that frame).
  int64_t returned_last_of_ = -1;
  bool camera_open_ = false, camera_opened_once_ = false;
};

Status ReplayImpl::Init() {
  scans_.reserve(options_.scan_dirs.size());
  for (const auto& dir : options_.scan_dirs) {
    auto loaded = LoadScan(dir);
    if (!loaded) {
      if (!options_.skip_unloadable_scans) return Error{"replay: " + loaded.error().message};
      issues_.push_back("replay: skipped: " + loaded.error().message);
      ++stats_.scans_skipped;
      continue;
    }
    for (const auto& issue : loaded->issues) issues_.push_back(dir.string() + "/" + issue.ToString());
    scans_.push_back(std::move(*loaded));
  }
  stats_.scans = static_cast<int64_t>(scans_.size());

  const ReplayFaults& f = options_.faults;
  drop_frames_.insert(f.drop_frames.begin(), f.drop_frames.end());
  wrong_size_frames_.insert(f.wrong_size_frames.begin(), f.wrong_size_frames.end());
  for (const auto& d : f.disconnects) disconnects_[d.before_frame] += d.grab_errors;
  const std::set<int64_t> duplicates(f.duplicate_timestamps.begin(), f.duplicate_timestamps.end());
  const std::set<int64_t> swaps(f.out_of_order.begin(), f.out_of_order.end());
  auto in_gap = [&](int64_t k) {
    for (const auto& g : f.position_gaps)
      if (k >= g.first && k < g.first + g.count) return true;
    return false;
  };

  int64_t report_number = 0, frame_number = 0;
  for (const Scan& scan : scans_) {
    PlayScan p;
    p.scan = &scan;
    p.first_frame_number = frame_number;
    frame_number += static_cast<int64_t>(scan.frames.size());
    std::error_code ec;
    p.has_can_log = fs::exists(scan.dir / "can.log", ec);

    // Position faults, in recorded numbering: duplicates copy the recorded
    // previous timestamp, swaps exchange neighbours, gaps remove.
    std::vector<std::pair<int64_t, PositionReport>> numbered;
    numbered.reserve(scan.positions.size());
    for (size_t i = 0; i < scan.positions.size(); ++i) {
      const PositionSample& s = scan.positions[i];
      PositionReport r{s.timestamp_ns, s.x_mm, s.y_mm};
      const int64_t k = report_number + static_cast<int64_t>(i);
      if (i > 0 && duplicates.count(k)) r.timestamp_ns = scan.positions[i - 1].timestamp_ns;
      numbered.emplace_back(k, r);
    }
    for (size_t i = 0; i + 1 < numbered.size(); ++i)
      if (swaps.count(numbered[i].first)) std::swap(numbered[i], numbered[i + 1]), ++i;
    std::vector<int64_t> delivered_numbers;
    for (const auto& [k, r] : numbered) {
      if (in_gap(k)) {
        ++stats_.reports_dropped_by_fault;
        continue;
      }
      p.reports.push_back(r);
      delivered_numbers.push_back(k);
    }
    const int64_t scan_reports_end = report_number + static_cast<int64_t>(scan.positions.size());
    for (const auto& e : f.can_errors) {
      if (e.before_report < report_number || e.before_report >= scan_reports_end) continue;
      // Before the first delivered report numbered k or later (a swap may deliver them out of order).
      size_t index = p.reports.size();
      for (size_t i = 0; i < delivered_numbers.size(); ++i)
        if (delivered_numbers[i] >= e.before_report) {
          index = i;
          break;
        }
      const int64_t t = scan.positions[size_t(e.before_report - report_number)].timestamp_ns;
      p.errors_before.emplace(index, PlayScan::InjectedErrors{&e, t});
    }
    report_number = scan_reports_end;

    // Reports a frame needs: up to the first delivered one at or after it.
    std::vector<int64_t> prefix_max(p.reports.size());
    int64_t m = INT64_MIN;
    for (size_t i = 0; i < p.reports.size(); ++i) prefix_max[i] = m = std::max(m, p.reports[i].timestamp_ns);
    p.reports_needed.reserve(scan.frames.size());
    for (const FrameEntry& fe : scan.frames) {
      const auto it = std::lower_bound(prefix_max.begin(), prefix_max.end(), fe.timestamp_ns);
      p.reports_needed.push_back(it == prefix_max.end() ? p.reports.size()
                                                        : static_cast<size_t>(it - prefix_max.begin()) + 1);
    }

    bool any = false;
    auto span = [&](int64_t t) {
      p.t0_ns = any ? std::min(p.t0_ns, t) : t;
      p.t_end_ns = any ? std::max(p.t_end_ns, t) : t;
      any = true;
    };
    for (const auto& r : p.reports) span(r.timestamp_ns);
    for (const auto& fe : scan.frames) span(fe.timestamp_ns);
    play_.push_back(std::move(p));
  }
  // Positions only: no camera face plays the frames, nothing to wait for.
  camera_done_.assign(play_.size(), options_.positions_only);
  for (const auto& j : f.clock_jumps) {
    if (j.at_frame >= frame_number)
      return Error{"replay faults: clock_jumps: frame " + std::to_string(j.at_frame) + " is past the replay's " +
                   std::to_string(frame_number) + " frames"};
    for (size_t s = 0; s < play_.size(); ++s) {
      const int64_t local = j.at_frame - play_[s].first_frame_number;
      if (local >= 0 && local < static_cast<int64_t>(play_[s].scan->frames.size())) {
        jumps_.push_back({s, play_[s].scan->frames[size_t(local)].timestamp_ns, &j});
        break;
      }
    }
  }

  timer_fd_ = ::timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
  if (timer_fd_ < 0) return Error{std::string("replay: timerfd_create: ") + std::strerror(errno)};
  return Status::Ok();
}

void ReplayImpl::ArmTimer(int64_t when_ns) {
  itimerspec spec{};
  if (when_ns >= 0) {
    // steady_clock is CLOCK_MONOTONIC on Linux; a time not in the future fires at once.
    const int64_t at = std::max<int64_t>(when_ns, 1);
    spec.it_value.tv_sec = at / 1000000000;
    spec.it_value.tv_nsec = at % 1000000000;
    if (when_ns == 0) spec.it_value = {0, 1}, ::timerfd_settime(timer_fd_, 0, &spec, nullptr);
    else ::timerfd_settime(timer_fd_, TFD_TIMER_ABSTIME, &spec, nullptr);
    return;
  }
  ::timerfd_settime(timer_fd_, 0, &spec, nullptr);
}

void ReplayImpl::DrainTimer() {
  uint64_t expirations = 0;
  while (::read(timer_fd_, &expirations, sizeof expirations) > 0) {
  }
}

int64_t ReplayImpl::ClockShiftNs(size_t scan, int64_t t_ns, bool positions) const {
  int64_t shift = 0;
  for (const auto& j : jumps_) {
    if (!(positions ? j.jump->positions : j.jump->frames)) continue;
    if (j.scan < scan || (j.scan == scan && t_ns >= j.from_ns)) shift += j.jump->step_ms * 1000000;
  }
  return shift;
}

int64_t ReplayImpl::DeliveredNs(int64_t t_ns) const {
  int64_t t = t_ns;
  if (options_.positions_only)
    t = scan_realtime_start_ns_ +
        static_cast<int64_t>(static_cast<double>(t_ns - play_[pos_scan_].t0_ns) / options_.speed);
  return t + ClockShiftNs(pos_scan_, t_ns, /*positions=*/true);
}

void ReplayImpl::DeliverCanErrors(PlayScan& p, size_t index, PositionBatch* batch) {
  const auto [first, last] = p.errors_before.equal_range(index);
  if (first == last) return;
  for (auto it = first; it != last; ++it) {
    const ReplayFaults::CanErrors& e = *it->second.errors;
    const int64_t t = it->second.t_ns;
    CanFrame error;
    error.error = true;
    error.id = *CanErrorClassBit(e.error_class);  // validated
    error.len = 8;
    error.timestamp_ns = DeliveredNs(t);
    const std::string line = FormatCandumpLine(error);
    for (int n = 0; n < e.count; ++n) {
      batch->candump_lines.push_back(line);
      batch->can_errors.push_back(CanErrorEvent{error.timestamp_ns, error.id});
      ++can_stats_.frames;
      ++can_stats_.errors_by_class[e.error_class];
    }
  }
  p.errors_before.erase(first, last);
}

// The next can.log line of the current scan, with its timestamp (a line that
// does not parse takes the previous line's time: it is still recorded).
bool ReplayImpl::NextCanLine(std::string* line, int64_t* t_ns) {
  if (have_pending_line_) {
    *line = pending_line_;
    *t_ns = pending_line_ns_;
    return true;
  }
  if (can_log_done_) return false;
  std::string text;
  while (std::getline(can_log_, text)) {
    if (!text.empty() && text.back() == '\r') text.pop_back();
    if (text.empty()) continue;
    auto parsed = ParseCandumpLine(text);
    if (parsed.ok()) pending_line_ns_ = parsed->timestamp_ns;
    pending_line_ = std::move(text);
    have_pending_line_ = true;
    *line = pending_line_;
    *t_ns = pending_line_ns_;
    return true;
  }
  can_log_done_ = true;
  return false;
}

Status ReplayImpl::PositionsOpen() { return Status::Ok(); }
void ReplayImpl::PositionsClose() {}

Status ReplayImpl::Read(PositionBatch* batch) {
  DrainTimer();
  std::unique_lock<std::mutex> lock(mu_);
  bool progressed = false;
  while (pos_scan_ < play_.size()) {
    const int64_t now = MonotonicNowNs();
    PlayScan& p = play_[pos_scan_];
    if (!started_) {
      if (now < next_start_ns_) {
        ArmTimer(next_start_ns_);
        break;
      }
      scan_wall_start_ns_ = now;
      scan_realtime_start_ns_ = RealtimeNowNs();
      ScanControlEvent start;
      start.kind = ScanControlEvent::Kind::kStart;
      start.timestamp_ns = DeliveredNs(p.t0_ns);
      start.meta = p.scan->meta;
      start.report_index = batch->reports.size();
      start.line_index = batch->candump_lines.size();
      batch->control.push_back(std::move(start));
      started_ = true;
      reports_sent_ = 0;
      can_log_.close();
      can_log_.clear();
      have_pending_line_ = false;
      pending_line_ns_ = p.t0_ns;
      can_log_done_ = !p.has_can_log;
      if (p.has_can_log) {
        can_log_.open(p.scan->dir / "can.log");
        if (!can_log_) {
          issues_.push_back((p.scan->dir / "can.log").string() + ": cannot open; no candump lines replayed");
          can_log_done_ = true;
        }
      }
      progressed = true;
    }
    int64_t next_due = -1;
    // Bounded batches: a long scan's reports (or a huge can.log) in fast mode
    // arrive over several Reads, the timer firing at once for the rest.
    bool capped = false;
    // can.log lines that are due and older than `before_ns`, in file order.
    auto send_lines = [&](int64_t before_ns) {
      std::string line;
      int64_t line_ns = 0;
      while (!capped && NextCanLine(&line, &line_ns) && line_ns < before_ns) {
        if (batch->candump_lines.size() >= static_cast<size_t>(options_.max_items_per_read)) {
          capped = true;
          break;
        }
        const int64_t due = DueNs(line_ns);
        if (due > now) {
          next_due = next_due < 0 ? due : std::min(next_due, due);
          break;
        }
        if (const int64_t shift = DeliveredNs(line_ns) - line_ns; shift != 0) {
          if (auto shifted = ShiftCandumpTimestamp(line, shift)) line = std::move(*shifted);
        }
        // A recorded error frame is delivered decoded too, as a live source's is.
        if (auto f = ParseCandumpLine(line); f.ok() && f->error) {
          batch->can_errors.push_back(CanErrorEvent{f->timestamp_ns, f->id});
        }
        batch->candump_lines.push_back(std::move(line));
        have_pending_line_ = false;
        ++can_stats_.frames;
      }
    };
    while (reports_sent_ < p.reports.size()) {
      if (batch->reports.size() >= static_cast<size_t>(options_.max_items_per_read)) {
        capped = true;
        break;
      }
      const int64_t due = DueNs(p.reports[reports_sent_].timestamp_ns);
      if (due > now) {
        next_due = due;
        break;
      }
      if (p.errors_before.count(reports_sent_)) {
        // Injected error frames go into the candump stream just before this report's line.
        send_lines(p.reports[reports_sent_].timestamp_ns);
        if (capped) break;
        DeliverCanErrors(p, reports_sent_, batch);
      }
      PositionReport r = p.reports[reports_sent_++];
      r.timestamp_ns = DeliveredNs(r.timestamp_ns);
      batch->reports.push_back(r);
      ++can_stats_.position_reports;
      progressed = true;
    }
    send_lines(INT64_MAX);
    if (!capped && reports_sent_ == p.reports.size() && can_log_done_ && !have_pending_line_)
      DeliverCanErrors(p, reports_sent_, batch);
    if (capped) {
      ArmTimer(0);
      break;
    }
    const bool all_sent = reports_sent_ == p.reports.size() && can_log_done_ && !have_pending_line_;
    if (!all_sent || !camera_done_[pos_scan_]) {
      ArmTimer(next_due);  // the camera re-arms it when it finishes the scan
      break;
    }
    const int64_t stop_due = DueNs(p.t_end_ns);
    if (stop_due > now) {
      ArmTimer(stop_due);
      break;
    }
    ScanControlEvent stop;
    stop.kind = ScanControlEvent::Kind::kStop;
    stop.timestamp_ns = DeliveredNs(p.t_end_ns);
    stop.report_index = batch->reports.size();
      stop.line_index = batch->candump_lines.size();
      batch->control.push_back(std::move(stop));
    ++pos_scan_;
    started_ = false;
    next_start_ns_ = now + static_cast<int64_t>(options_.inter_scan_gap_ms) * 1000000;
    progressed = true;
  }
  if (pos_scan_ >= play_.size()) ArmTimer(-1);
  lock.unlock();
  if (progressed) cv_.notify_all();
  return Status::Ok();
}

Status ReplayImpl::CameraOpen() {
  std::lock_guard<std::mutex> lock(mu_);
  if (camera_opened_once_ && !camera_open_) ++camera_stats_.reconnects;
  camera_open_ = camera_opened_once_ = true;
  return Status::Ok();
}

void ReplayImpl::CameraClose() {
  std::lock_guard<std::mutex> lock(mu_);
  camera_open_ = false;
}

Result<std::optional<CameraFrame>> ReplayImpl::Grab(int timeout_ms) {
  const int64_t deadline = MonotonicNowNs() + static_cast<int64_t>(std::max(timeout_ms, 0)) * 1000000;
  std::unique_lock<std::mutex> lock(mu_);
  if (!camera_open_) return Error{"replay camera: Grab before Open"};
  if (returned_last_of_ >= 0) {
    camera_done_[returned_last_of_] = true;
    returned_last_of_ = -1;
    ArmTimer(0);
  }
  while (true) {
    if (auto it = disconnects_.find(next_frame_number_); it != disconnects_.end() && it->second > 0) {
      --it->second;
      camera_open_ = false;
      return Error{"replay camera: injected disconnect before frame " + std::to_string(next_frame_number_)};
    }
    if (cam_scan_ >= play_.size()) return std::optional<CameraFrame>();
    PlayScan& p = play_[cam_scan_];
    if (cam_frame_ >= p.scan->frames.size()) {
      // Only reached for a scan without frames (or with every frame skipped).
      camera_done_[cam_scan_] = true;
      ++cam_scan_;
      cam_frame_ = 0;
      ArmTimer(0);
      continue;
    }
    // Wait for the scan's start and the bracketing reports, then the pace.
    const bool gate = pos_scan_ == cam_scan_ && started_ && reports_sent_ >= p.reports_needed[cam_frame_];
    const int64_t now = MonotonicNowNs();
    int64_t wait_until = deadline;
    if (gate) {
      const int64_t due = DueNs(p.scan->frames[cam_frame_].timestamp_ns);
      if (due <= now) {
        const size_t k = cam_frame_;
        const int64_t number = next_frame_number_++;
        ++cam_frame_;
        const bool last = cam_frame_ == p.scan->frames.size();
        const size_t scan_index = cam_scan_;
        if (last) ++cam_scan_, cam_frame_ = 0;
        auto finish_scan = [&] {
          if (!last) return;
          camera_done_[scan_index] = true;
          ArmTimer(0);
        };
        if (drop_frames_.count(number)) {
          ++stats_.frames_dropped_by_fault;
          finish_scan();
          continue;
        }
        lock.unlock();
        auto image = LoadFrameImage(*p.scan, k, options_.image_limits);
        cv::Mat heatmap;
        bool heatmap_failed = false;
        if (image.ok() && options_.heatmaps && p.scan->has_heatmaps) {
          auto h = LoadHeatmap(*p.scan, k, options_.image_limits);
          if (h.ok()) heatmap = std::move(*h);
          else heatmap_failed = true;
        }
        lock.lock();
        if (heatmap_failed) ++stats_.heatmaps_unreadable;
        if (!image.ok()) {
          ++stats_.frames_unreadable;
          ++camera_stats_.unreadable;
          finish_scan();
          if (MonotonicNowNs() >= deadline) return std::optional<CameraFrame>();
          continue;
        }
        if (last) returned_last_of_ = static_cast<int64_t>(scan_index);
        CameraFrame frame;
        frame.image = std::move(*image);
        frame.heatmap = std::move(heatmap);
        if (wrong_size_frames_.count(number)) {
          cv::resize(frame.image, frame.image, cv::Size(std::max(1, frame.image.cols / 2), std::max(1, frame.image.rows / 2)),
                     0, 0, cv::INTER_AREA);
          if (!frame.heatmap.empty())
            cv::resize(frame.heatmap, frame.heatmap, frame.image.size(), 0, 0, cv::INTER_AREA);
        }
        frame.timestamp_ns = p.scan->frames[k].timestamp_ns;
        frame.timestamp_ns += ClockShiftNs(scan_index, frame.timestamp_ns, /*positions=*/false);
        frame.frame_id = static_cast<uint64_t>(number);
        ++camera_stats_.frames;
        return std::optional<CameraFrame>(std::move(frame));
      }
      wait_until = std::min(deadline, due);
    }
    if (now >= deadline) {
      ++camera_stats_.timeouts;
      return std::optional<CameraFrame>();
    }
    cv_.wait_for(lock, std::chrono::nanoseconds(wait_until - now));
  }
}

class ReplayCamera : public FrameSource {
 public:
  explicit ReplayCamera(std::shared_ptr<ReplayImpl> replay) : replay_(std::move(replay)) {}
  std::string Name() const override { return "replay"; }
  Status Open() override { return replay_->CameraOpen(); }
  void Close() override { replay_->CameraClose(); }
  Result<std::optional<CameraFrame>> Grab(int timeout_ms) override { return replay_->Grab(timeout_ms); }
  CameraStats Stats() const override { return replay_->CameraStatsNow(); }
  bool Exhausted() const override { return replay_->CameraExhausted(); }

 private:
  std::shared_ptr<ReplayImpl> replay_;
};

class ReplayPositions : public PositionSource {
 public:
  explicit ReplayPositions(std::shared_ptr<ReplayImpl> replay) : replay_(std::move(replay)) {}
  std::string Name() const override { return "replay"; }
  Status Open() override { return replay_->PositionsOpen(); }
  void Close() override { replay_->PositionsClose(); }
  int Fd() const override { return replay_->PositionsFd(); }
  Status Read(PositionBatch* batch) override { return replay_->Read(batch); }
  CanStats Stats() const override { return replay_->PositionStatsNow(); }
  bool Exhausted() const override { return replay_->PositionsExhausted(); }

 private:
  std::shared_ptr<ReplayImpl> replay_;
};

std::unique_ptr<FrameSource> ReplayImpl::Camera() { return std::make_unique<ReplayCamera>(shared_from_this()); }
std::unique_ptr<PositionSource> ReplayImpl::Positions() {
  ArmTimer(0);  // the first kStart is due at once
  return std::make_unique<ReplayPositions>(shared_from_this());
}

}  // namespace

Result<std::shared_ptr<Replay>> Replay::Create(const ReplayOptions& options) {
  std::string error;
  if (!options.IsValid(&error)) return Error{error};
  auto replay = std::make_shared<ReplayImpl>(options);
  if (Status s = replay->Init(); !s) return s.error();
  return std::shared_ptr<Replay>(replay);
}

}  // namespace combwatch::drivers
