// The recorder thread: the current scan, its spool and its storage faults.
#include "daemon/lifecycle/daemon_impl.h"

namespace combwatch::daemon::detail {

// ---------------------------------------------------------------------------
// Recorder: the current scan.

// A spool or diagnostics write the disk refused: the storage component goes
// to ERROR with the reason and recording waits for the disk (any thread).
void Daemon::MarkStorageFailed(const std::string& what) {
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    storage_write_failed_ = true;
    storage_error_ = what;
  }
  storage_blocked_ = true;
}

void Daemon::StorageFailed(const std::string& what) {
  const std::string scan_id = session_ ? session_->meta().scan_id : std::string();
  log_.Error("storage", what + "; recording stops until the disk accepts writes again", scan_id);
  MarkStorageFailed(what);
  StopScan(/*interrupted=*/true, "write failed: " + what);
}

// Whether the spool takes writes again after a failure: a probe file of
// kProbeBytes written, synced and removed. Free space figures say little on
// their own (reserved blocks, quotas, a tmpfs); a write that succeeds does.
// A disk that fills again during the next scan stops that one cleanly too.
bool Daemon::StorageAcceptsWrites(std::string* why) {
  constexpr size_t kProbeBytes = 1 << 20;
  const fs::path probe = scans_dir_ / ".write-probe";
  const int fd = ::open(probe.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) {
    *why = std::string("cannot create ") + probe.string() + ": " + std::strerror(errno);
    return false;
  }
  const std::vector<char> zeros(kProbeBytes, 0);
  size_t done = 0;
  int err = 0;
  while (done < zeros.size()) {
    const ssize_t w = ::write(fd, zeros.data() + done, zeros.size() - done);
    if (w < 0 && errno == EINTR) continue;
    if (w <= 0) {
      err = w < 0 ? errno : EIO;
      break;
    }
    done += size_t(w);
  }
  if (!err && ::fsync(fd) != 0) err = errno;
  ::close(fd);
  ::unlink(probe.c_str());
  if (err) {
    *why = std::string("a ") + std::to_string(kProbeBytes >> 20) + " MiB test write failed: " + std::strerror(err);
    if (const char* name = ::strerrorname_np(err)) *why += std::string(" (") + name + ")";
  }
  return err == 0;
}

void Daemon::StartScan(const drivers::ScanControlEvent& control) {
  if (session_) StopScan(/*interrupted=*/true, "a new scan started before this one stopped");
  ScanMeta meta = control.meta ? *control.meta : LiveScanMeta(config_, control.timestamp_ns ? control.timestamp_ns : RealtimeNowNs(), control.scan_number);
  if (control.meta && !drivers_.replay_camera) {
    // Recorded gantry motion, live frames: the camera's size is the configured one.
    meta.width = config_.scan.image_width;
    meta.height = config_.scan.image_height;
  }
  if (meta.robot.empty()) meta.robot = config_.labels.robot;
  if (meta.side.empty()) meta.side = config_.labels.side;
  if (storage_blocked_) {
    // Try again: the disk may take writes now.
    std::string why;
    if (!StorageAcceptsWrites(&why)) {
      log_.Error("storage", "scan " + meta.scan_id + " not recorded: the state directory still refuses writes (" +
                                why + ")", meta.scan_id);
      if (metrics_) metrics_->CountScan(ScanOutcome::kFailed);
      return;
    }
    storage_blocked_ = false;
    {
      std::lock_guard<std::mutex> lock(state_mutex_);
      storage_write_failed_ = false;
      storage_error_.clear();
    }
    log_.Info("storage", "the state directory accepts writes again; recording resumes", meta.scan_id);
  }
  StreamOptions stream;
  // A replay as fast as possible is not real time: registration may take the
  // time it needs. Anything live (or paced) must never hold up recording.
  stream.block_when_full = drivers_.replay_camera && config_.replay.speed == 0;
  // Each queued task holds a decoded frame and each prepared one four float
  // planes (33 MB at 1920x1080): keep just enough work queued to feed the
  // workers, not the library's default.
  {
    const int t = config_.diagnostics.threads > 0 ? config_.diagnostics.threads
                                                  : int(std::max(1u, std::thread::hardware_concurrency()));
    stream.max_tasks = size_t(2 * t + 2);
  }
  stream.heatmap_source = "none";
  DiagnoseOptions d = config_.diagnostics.ToDiagnoseOptions();
  ScanSession::HeatmapFn heatmap;
  if (onnx_) {
    stream.heatmap_source = "onnx";
    heatmap = [p = onnx_](const cv::Mat& image) { return p->Run(image); };
  } else if (d.heatmaps != HeatmapSource::kNone) {
    stream.heatmap_source = "scan";  // the frames' own heatmaps (replay), where they have one
  }
  if (metrics_) stream.on_pair = [m = metrics_.get()](const PairDiagnosis& p) { m->ObservePairRegistration(p.seconds); };
  // Live sources run in real time (so do positions replayed for a live
  // camera: re-timed onto the wall clock); a paced replay at its speed; a
  // replay as fast as possible has receipt times that say nothing.
  // A threshold of 0 turns the filters off (rate 0; the default threshold stays, valid).
  ClockStepOptions clock;
  if (const double threshold_ms = config_.scan.clock_step_threshold_ms; threshold_ms > 0) {
    clock.rate = drivers_.replay_camera ? config_.replay.speed : 1.0;
    clock.threshold_ns = int64_t(threshold_ms * 1e6);
  } else {
    clock.rate = 0;
  }
  auto s = ScanSession::Start(scans_dir_, meta, d, std::move(stream), heatmap, clock);
  if (!s.ok()) {
    log_.Error("recorder", "cannot start scan " + meta.scan_id + ": " + s.error().message, meta.scan_id);
    if (metrics_) metrics_->CountScan(ScanOutcome::kFailed);
    return;
  }
  session_ = std::move(s).value();
  last_frame_wall_ = Clock::now();
  scan_in_progress_ = true;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    current_scan_id_ = session_->meta().scan_id;
  }
  if (metrics_) metrics_->SetScanInProgress(true);
  log_.Info("recorder", "scan started in " + session_->dir().string(), session_->meta().scan_id);
}

// Logs and counts the clock steps the session removed from its timestamps.
void Daemon::ReportClockSteps() {
  if (!session_) return;
  for (const SessionClockStep& c : session_->TakeClockSteps()) {
    char what[160];
    std::snprintf(what, sizeof what, "host clock stepped %+.3f s in the %s timestamps", double(c.step.step_ns) * 1e-9,
                  c.stream.c_str());
    std::string where = c.frame_index >= 0 ? " at frame " + std::to_string(c.frame_index) : "";
    log_.Warn("recorder", what + where + ": removed, the scan keeps one timeline", session_->meta().scan_id);
    if (metrics_) metrics_->AddClockSteps(c.stream, 1);
  }
}

void Daemon::StopScan(bool interrupted, const std::string& reason) {
  if (!session_) return;
  HandOver(std::move(session_), interrupted, reason);
  scan_in_progress_ = false;
  if (metrics_) metrics_->SetScanInProgress(false);
}

void Daemon::HandOver(std::unique_ptr<ScanSession> session, bool interrupted, const std::string& reason) {
  ++finishing_;
  std::lock_guard<std::mutex> lock(finish_mutex_);
  finish_queue_.push_back({std::move(session), interrupted, reason});
  finish_cv_.notify_one();
}

void Daemon::Recorder() {
  const auto inactivity = std::chrono::duration<double>(config_.scan.inactivity_timeout_s);
  for (;;) {
    heartbeat_rec_ = RealtimeNowNs();
    auto e = events_.Pop(std::chrono::milliseconds(100));
    if (!e) {
      if (session_ && Clock::now() - last_frame_wall_ > inactivity) {
        log_.Warn("recorder", "no frame for " + std::to_string(config_.scan.inactivity_timeout_s) +
                                  " s and no stop: scan ends as interrupted", session_->meta().scan_id);
        StopScan(/*interrupted=*/true, "inactivity timeout");
      }
      if (stop_ && events_.size() == 0) break;
      continue;
    }
    if (auto* f = std::get_if<FrameEvent>(&*e)) {
      if (!session_) {
        std::lock_guard<std::mutex> lock(stats_mutex_);
        ++frames_dropped_no_scan_;
        continue;
      }
      last_frame_wall_ = Clock::now();
      if (Status st = session_->AddFrame(f->frame, f->received_ns); !st) StorageFailed(st.error().message);
      ReportClockSteps();
    } else if (auto* b = std::get_if<BatchEvent>(&*e)) {
      if (!session_) continue;  // between scans: the gantry's idle reports are not recorded
      for (const auto& line : b->batch.candump_lines) {
        if (Status st = session_->AddCanLine(line, b->received_ns); !st) {
          StorageFailed(st.error().message);
          break;
        }
      }
      if (!session_) continue;
      for (const auto& r : b->batch.reports) {
        if (Status st = session_->AddPosition(r, b->received_ns); !st) {
          StorageFailed(st.error().message);
          break;
        }
      }
      ReportClockSteps();
    } else if (auto* c = std::get_if<ControlEvent>(&*e)) {
      if (c->control.kind == drivers::ScanControlEvent::Kind::kStart) StartScan(c->control);
      else StopScan(/*interrupted=*/false, "");
    } else if (auto* p = std::get_if<ParkEvent>(&*e)) {
      StopScan(/*interrupted=*/true, p->reason);
    }
  }
  if (session_) StopScan(/*interrupted=*/true, "daemon stopping");
}

}  // namespace combwatch::daemon::detail
