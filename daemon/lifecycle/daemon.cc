#include "daemon/lifecycle/daemon.h"

#include "daemon/lifecycle/daemon_impl.h"
#include "daemon/lifecycle/report_pages.h"

namespace combwatch::daemon {
namespace detail {

// ---- configuration -> library options ----

ScanMeta LiveScanMeta(const DaemonConfig& c, int64_t start_ns, int64_t scan_number) {
  ScanMeta m;
  const std::string stamp = FormatUtc(start_ns, "%Y%m%dT%H%M%SZ");
  const std::string robot = c.labels.robot.empty() ? "robot" : c.labels.robot;
  // robot[-side]-stamp[-number], appended piece by piece (GCC 12's
  // -Wrestrict misreads "-" + side inside a longer sum).
  m.scan_id = robot;
  for (const std::string& part : {c.labels.side, std::string(stamp),
                                  scan_number >= 0 ? std::to_string(scan_number) : std::string()}) {
    if (!part.empty()) m.scan_id.append("-").append(part);
  }
  m.robot = c.labels.robot;
  m.side = c.labels.side;
  m.pixel_size_um = c.scan.pixel_size_um;
  m.width = c.scan.image_width;
  m.height = c.scan.image_height;
  if (c.scan.mm_to_px) {
    m.mm_to_px = *c.scan.mm_to_px;
  } else {
    const double s = 1000.0 / c.scan.pixel_size_um;
    m.mm_to_px = {s, 0, 0, s};
  }
  return m;
}



Result<Drivers> MakeDrivers(const DaemonConfig& c, const drivers::ReplayFaults& faults, int replay_gap_ms) {
  Drivers d;
  const bool camera_replay = c.camera.driver == CameraDriver::kReplay;
  const bool positions_replay = c.positions.driver == PositionDriver::kReplay;
  if (camera_replay && !positions_replay)
    return Error{"camera.driver \"replay\" needs positions.driver \"replay\": the replay's frames need its positions"};
  if (positions_replay) {
    auto r = drivers::Replay::Create(ReplayOptionsFrom(c, faults, replay_gap_ms));
    if (!r.ok()) return r.error();
    d.replay = *r;
    if (camera_replay) d.camera = d.replay->Camera();
    d.replay_camera = camera_replay;
    d.positions = d.replay->Positions();
  }
  if (!camera_replay) {
    if (c.camera.driver == CameraDriver::kAravis) {
      auto o = AravisOptionsFrom(c.camera);
      if (!o.ok()) return o.error();
      d.camera = drivers::MakeAravisCamera(*o);
    } else {
      auto o = V4l2OptionsFrom(c.camera);
      if (!o.ok()) return o.error();
      d.camera = drivers::MakeV4l2Camera(*o);
    }
  }
  if (!positions_replay) {
    auto o = SocketCanOptionsFrom(c.positions);
    if (!o.ok()) return o.error();
    auto p = drivers::MakeSocketCanPositions(*o);
    if (!p.ok()) return p.error();
    d.positions = std::move(p).value();
  }
  if (GpioConfigured(c.gpio)) {
    auto o = GpioOptionsFrom(c.gpio);
    if (!o.ok()) return o.error();
    d.gpio = drivers::MakeGpioLines(*o);
  }
  return d;
}

// ---------------------------------------------------------------------------
// Main loop.

void Daemon::UpdateDriverMetrics() {
  if (!metrics_) return;
  std::lock_guard<std::mutex> lock(stats_mutex_);
  const auto& c = camera_stats_;
  metrics_->AddFramesDropped("incomplete", c.incomplete - camera_exported_.incomplete);
  metrics_->AddFramesDropped("wrong_format", c.wrong_format - camera_exported_.wrong_format);
  metrics_->AddFramesDropped("unreadable", c.unreadable - camera_exported_.unreadable);
  camera_exported_ = c;
  metrics_->AddFramesDropped("recorder_backlog", frames_dropped_backlog_ - exported_backlog_);
  metrics_->AddFramesDropped("no_scan", frames_dropped_no_scan_ - exported_no_scan_);
  metrics_->AddFramesDropped("device_gap", frames_dropped_gap_ - exported_gap_);
  exported_backlog_ = frames_dropped_backlog_;
  exported_no_scan_ = frames_dropped_no_scan_;
  exported_gap_ = frames_dropped_gap_;
  metrics_->AddCanFrames(can_stats_.frames - can_exported_.frames);
  for (const auto& [cls, n] : can_stats_.errors_by_class) {
    const auto it = can_exported_.errors_by_class.find(cls);
    metrics_->AddCanErrors(cls, n - (it == can_exported_.errors_by_class.end() ? 0 : it->second));
  }
  if (can_stats_.overflow_drops != can_exported_.overflow_drops)
    metrics_->AddCanErrors("rx_overflow", can_stats_.overflow_drops - can_exported_.overflow_drops);
  can_exported_ = can_stats_;
}

HealthReport Daemon::EvaluateNow() {
  HealthInputs in;
  in.now_ns = RealtimeNowNs();
  in.started_ns = started_ns_;
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    in.last_scan = last_summary_;
    in.last_scan_completed_ns = last_scan_completed_ns_;
    in.recent_best_success_ratio = recent_best_success_;
    in.camera = camera_state_;
    in.positions = positions_state_;
    PositionsFault(in.now_ns, &in.positions);
    in.storage_write_failed = storage_write_failed_ || !history_write_error_.empty();
    in.storage_error = storage_write_failed_ ? storage_error_ : history_write_error_;
  }
  struct statvfs vfs;
  if (statvfs(state_dir_.c_str(), &vfs) == 0) in.storage_free_bytes = double(vfs.f_bavail) * double(vfs.f_frsize);
  if (mapping_) {
    in.mapping_queue_depth = mapping_->QueueDepth();
    in.last_mapping_job_failed = mapping_->LastFailed(&in.mapping_error);
  }
  combwatch::HealthThresholds t;
  {
    std::lock_guard<std::mutex> lock(thresholds_mutex_);
    t = thresholds_;
  }
  return EvaluateHealth(in, t);
}

void Daemon::Tick() {
  UpdateDriverMetrics();
  const HealthReport report = EvaluateNow();
  if (metrics_) {
    if (mapping_) metrics_->SetMappingQueueDepth(int64_t(mapping_->QueueDepth()));
    metrics_->PublishHealth(report);
  }
  if (drivers_.gpio) (void)drivers_.gpio->SetFault(report.AnyError());
  std::string status = "idle";
  if (scan_in_progress_) {
    std::lock_guard<std::mutex> lock(state_mutex_);  // the recorder thread writes it
    status = "recording " + current_scan_id_;
  }
  status += "; health " + std::string(ComponentStatusName(report.Worst()));
  (void)notifier_.SetStatus(status);
}

void Daemon::Reload() {
  (void)notifier_.Reloading();
  if (options_.config_path.empty()) {
    log_.Info("daemon", "SIGHUP: no configuration file to reload");
  } else {
    auto r = ReloadSettings(options_.config_path, options_.config_as_loaded);
    if (!r.ok()) {
      log_.Error("config", "reload failed, keeping the running settings: " + r.error().message);
    } else {
      log_.SetLevel(r->settings.log_level);
      {
        std::lock_guard<std::mutex> lock(thresholds_mutex_);
        thresholds_ = r->settings.health;
        if (metrics_) metrics_->PublishThresholds(thresholds_);
      }
      for (const auto& key : r->restart_required) log_.Warn("config", key + " changed: takes effect after a restart");
      log_.Info("config", "reloaded log level and health thresholds");
    }
  }
  (void)notifier_.Ready();
}

bool Daemon::ReplayDone() {
  if (!drivers_.replay || !acquisition_done_) return false;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    if (!pending_records_.empty()) return false;
  }
  if (events_.size() != 0 || scan_in_progress_ || finishing_ != 0) return false;
  if (options_.wait_for_mapping && mapping_) {
    // The history itself, not the worker's last look: a job queued just now,
    // or claimed and still being submitted, is not in that count yet (the
    // Slurm worker refreshes it after its submissions and polls). And a job
    // the history calls done may still be having its fused map made.
    if (mapping_->Busy()) return false;
    std::lock_guard<std::mutex> lock(history_mutex_);
    if (!history_) return true;
    const auto open_jobs = history_->PendingJobCount();
    if (!open_jobs.ok() || *open_jobs != 0) return false;
  }
  return true;
}

// ---------------------------------------------------------------------------
// Start-up, one step each; false: the daemon cannot run (logged).

bool Daemon::CreateStateDirectories() {
  state_dir_ = config_.daemon.state_dir;
  scans_dir_ = state_dir_ / "scans";
  diagnostics_dir_ = state_dir_ / "diagnostics";
  maps_dir_ = state_dir_ / "maps";
  std::error_code ec;
  for (const auto& d : {scans_dir_, diagnostics_dir_, maps_dir_}) {
    fs::create_directories(d, ec);
    if (ec) {
      log_.Error("daemon", "cannot create " + d.string() + ": " + ec.message());
      return false;
    }
  }

  return true;
}

// Signals arrive through a signalfd in the main loop only; -1 on failure.
int Daemon::BlockSignals() {
  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &mask, nullptr);
  const int sfd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
  if (sfd < 0) {
    log_.Error("daemon", std::string("signalfd: ") + std::strerror(errno));
    return -1;
  }

  return sfd;
}

bool Daemon::OpenDrivers() {
  auto drivers = MakeDrivers(config_, options_.replay_faults, options_.replay_gap_ms);
  if (!drivers.ok()) {
    log_.Error("drivers", drivers.error().message);
    return false;
  }
  drivers_ = std::move(drivers).value();
  if (drivers_.replay) {
    for (const auto& issue : drivers_.replay->Issues()) log_.Warn("replay", issue);
  }

  return true;
}

void Daemon::ChooseLabels() {
  // One robot and side on every series (docs/metrics.md): [labels]; where it
  // is empty, the first replayed scan's scan.json; else "unknown".
  const ScanMeta* first_replayed =
      drivers_.replay && !drivers_.replay->Scans().empty() ? &drivers_.replay->Scans().front().meta : nullptr;
  if (!config_.labels.robot.empty()) {
    robot_ = config_.labels.robot;
  } else if (first_replayed && !first_replayed->robot.empty()) {
    robot_ = first_replayed->robot;
  }
  if (!config_.labels.side.empty()) {
    side_ = config_.labels.side;
  } else if (first_replayed && !first_replayed->side.empty()) {
    side_ = first_replayed->side;
  }

}

bool Daemon::ServeMetrics() {
  MetricsOptions mo;
  mo.bind = config_.metrics.bind;
  mo.build_version = options_.version;
  mo.robot = robot_;
  mo.side = side_;
  // The reports beside /metrics, on the same bind (loopback by default).
  // The index never waits for the history: while another thread holds it
  // (retention removing a spool, a slow write), the rows of the last index
  // serve, so a browser cannot hold up a scrape.
  struct RowCache {
    std::mutex mutex;
    std::vector<ScanRecord> rows;
  };
  auto cache = std::make_shared<RowCache>();
  mo.pages.push_back({kReportsPrefix, ReportPages(diagnostics_dir_, [this, cache] {
                        std::unique_lock<std::mutex> history_lock(history_mutex_, std::try_to_lock);
                        if (history_lock.owns_lock() && history_) {
                          HistoryQuery q;
                          q.last = kReportIndexLimit;
                          auto rows = history_->Scans(q);
                          history_lock.unlock();
                          if (rows.ok()) {
                            std::lock_guard<std::mutex> lock(cache->mutex);
                            cache->rows = std::move(rows).value();
                          }
                        }
                        std::lock_guard<std::mutex> lock(cache->mutex);
                        return cache->rows;
                      })});
  mo.pages.push_back({kMapsPrefix, MapPages(maps_dir_)});
  mo.server_threads = 4;  // scrapes and report downloads side by side
  auto metrics = MetricsExporter::Create(mo);
  if (!metrics.ok()) {
    log_.Error("metrics", "cannot serve metrics on " + config_.metrics.bind + ": " + metrics.error().message);
    return false;
  }
  metrics_ = std::move(metrics).value();
  metrics_->PublishThresholds(thresholds_);
  log_.Info("metrics", "serving /metrics on " + metrics_->address() + " (the scan reports under /scans/, the maps under /maps/)" +
                           " as robot \"" + robot_ + "\" side \"" + side_ + "\"");

  return true;
}

// A history that cannot be opened is a storage fault, not the end: the
// daemon still records and exports.
void Daemon::OpenHistory() {
  HistoryOptions ho;
  ho.recover_running_jobs = true;  // a job a crashed daemon left running runs again
  auto history = HistoryDb::Open(state_dir_ / "history.db", ho);
  if (!history.ok()) {
    // The daemon still records and exports; the history is reported as a storage fault.
    log_.Error("history", history.error().message);
    std::lock_guard<std::mutex> lock(state_mutex_);
    storage_write_failed_ = true;
    storage_error_ = history.error().message;
  } else {
    {
      std::lock_guard<std::mutex> lock(history_mutex_);  // the /scans/ index reads it from a server thread
      history_ = std::move(history).value();
    }
    if (history_->recovered_jobs() > 0)
      log_.Warn("mapping", std::to_string(history_->recovered_jobs()) + " mapping job(s) left running by a previous run queued again");
  }
}

bool Daemon::LoadBeeDetector() {
  if (config_.diagnostics.heatmaps == HeatmapSource::kOnnx) {
    DiagnoseOptions d = config_.diagnostics.ToDiagnoseOptions();
    auto onnx = OnnxHeatmapProvider::Create(d.onnx);
    if (!onnx.ok()) {
      log_.Error("diagnostics", "bee detector: " + onnx.error().message);
      return false;
    }
    onnx_ = std::move(onnx).value();
  }

  return true;
}

// The rolling fused map as both backends keep it: into maps/, and the
// scan's report redrawn after it is replaced (it then links the fused map).
FusedMapOptions Daemon::FusedMapOptionsOf() {
  FusedMapOptions f;
  f.fuse_last = config_.mapping.fuse_last;
  f.fused_root = maps_dir_.string();
  f.on_fused = [this](const MappingJob& job) { RedrawReportOnMap(job); };
  return f;
}

void Daemon::StartMappingWorker() {
  if (history_ && config_.mapping.backend == MappingBackend::kLocal) {
    MappingWorkerOptions wo;
    wo.command = config_.mapping.command;
    wo.extra_args = config_.mapping.extra_args;
    wo.priority.nice = config_.mapping.nice;
    wo.fused = FusedMapOptionsOf();
    auto* hist = history_.get();
    auto* m = metrics_.get();
    mapping_ = std::make_unique<MappingWorker>(wo, *hist, history_mutex_, log_, [this, m](const MappingJob& job, bool ok) {
      m->CountMappingJob(ok ? MappingOutcome::kDone : MappingOutcome::kFailed);
      if (ok) RedrawReportOnMap(job);
    });
  } else if (history_ && config_.mapping.backend == MappingBackend::kSlurm) {
    SlurmMappingWorkerOptions so;
    so.command = config_.mapping.command;
    so.extra_args = config_.mapping.extra_args;
    so.partition = config_.mapping.partition;
    so.chunk = config_.mapping.chunk;
    so.cpus_per_task = config_.mapping.cpus_per_task;
    so.sbatch_args = config_.mapping.sbatch_args;
    so.poll_seconds = config_.mapping.poll_seconds;
    so.submit_retry_seconds = config_.mapping.submit_retry_seconds;
    so.priority.nice = config_.mapping.nice;
    so.fused = FusedMapOptionsOf();
    auto* m = metrics_.get();
    mapping_ = std::make_unique<SlurmMappingWorker>(so, *history_, history_mutex_, log_,
                                                    [this, m](const MappingJob& job, bool ok) {
      m->CountMappingJob(ok ? MappingOutcome::kDone : MappingOutcome::kFailed);
      if (ok) RedrawReportOnMap(job);
    });
  }

}

// Signals, ticks, the watchdog and the end of a replay, until a stop.
void Daemon::MainLoop(int sfd) {
  std::optional<Clock::time_point> replay_done_at;
  Clock::time_point next_tick = Clock::now();
  bool stopping = false;
  while (!stopping) {
    pollfd p{sfd, POLLIN, 0};
    const int wait_ms = int(std::max<int64_t>(
        0, std::chrono::duration_cast<std::chrono::milliseconds>(next_tick - Clock::now()).count()));
    const int n = poll(&p, 1, std::min(wait_ms, 250));
    if (n > 0 && (p.revents & POLLIN)) {
      signalfd_siginfo si;
      while (read(sfd, &si, sizeof si) == ssize_t(sizeof si)) {
        if (si.ssi_signo == SIGHUP) {
          Reload();
        } else {
          log_.Info("daemon", std::string("signal ") + strsignal(int(si.ssi_signo)) + ": stopping");
          stopping = true;
        }
      }
    }
    const auto now = Clock::now();
    if (now >= next_tick) {
      next_tick = now + std::chrono::milliseconds(500);
      Tick();
    }
    // The watchdog is fed only while the threads doing the work are alive.
    const int64_t stale_ns = 30'000'000'000;  // a loop that has not turned for 30 s is stuck
    const int64_t t = RealtimeNowNs();
    const bool acq_ok = acquisition_done_ || t - heartbeat_acq_ < stale_ns;
    const bool rec_ok = t - heartbeat_rec_ < stale_ns;
    if (acq_ok && rec_ok) (void)notifier_.WatchdogIfDue();
    if (options_.exit_after_replay && ReplayDone()) {
      if (!replay_done_at) {
        replay_done_at = now;
        Tick();
        log_.Info("daemon", "replay finished; exiting after the final scrape window (" +
                                std::to_string(options_.final_scrape_seconds) + " s)");
      } else if (now - *replay_done_at >= std::chrono::duration<double>(options_.final_scrape_seconds)) {
        stopping = true;
      }
    }
  }

}

int Daemon::Run() {
  if (!CreateStateDirectories()) return 1;
  const int sfd = BlockSignals();
  if (sfd < 0) return 1;
  if (!OpenDrivers()) {
    close(sfd);
    return 1;
  }
  ChooseLabels();
  if (!ServeMetrics()) {
    close(sfd);
    return 1;
  }
  OpenHistory();
  RecoverPartialScans();
  RestoreLastScan();
  if (!LoadBeeDetector()) {
    close(sfd);
    return 1;
  }
  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    camera_state_.down_since_ns = positions_state_.down_since_ns = RealtimeNowNs();
  }
  StartMappingWorker();

  std::thread recorder([this] { Recorder(); });
  std::thread finisher([this] { Finisher(); });
  std::thread acquisition([this] { Acquisition(); });
  if (mapping_) mapping_->Start();

  (void)notifier_.Ready("serving metrics on " + metrics_->address());
  log_.Info("daemon", "ready");
  MainLoop(sfd);

  (void)notifier_.Stopping("stopping");
  stop_ = true;
  events_.WakeAll();
  acquisition.join();
  // The current scan is parked (kept .partial, marked interrupted); queued events are dropped.
  events_.Push(ParkEvent{"daemon stopping (SIGTERM)"}, false);
  recorder.join();
  {
    std::lock_guard<std::mutex> lock(finish_mutex_);
    finish_cv_.notify_all();
  }
  finisher.join();
  if (mapping_) mapping_->Stop();
  Tick();
  drivers_.camera->Close();
  drivers_.positions->Close();
  if (drivers_.gpio) drivers_.gpio->Close();
  close(sfd);
  log_.Info("daemon", "stopped");
  return 0;
}

}  // namespace detail

int RunDaemon(const DaemonOptions& options, Logger& log) {
  detail::Daemon d(options, log);
  return d.Run();
}

}  // namespace combwatch::daemon
