#include "daemon/lifecycle/daemon.h"

#include <signal.h>
#include <sys/signalfd.h>
#include <sys/statvfs.h>
#include <fcntl.h>
#include <poll.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <condition_variable>
#include <cstring>
#include <ctime>
#include <deque>
#include <fstream>
#include <map>
#include <mutex>
#include <optional>
#include <thread>
#include <variant>

#include <nlohmann/json.hpp>

#include "core/clock.h"
#include "core/io/atomic_file.h"
#include "daemon/config/driver_options.h"
#include "daemon/lifecycle/backoff.h"
#include "daemon/lifecycle/frame_stall.h"
#include "daemon/lifecycle/mapping_worker.h"
#include "daemon/lifecycle/slurm_mapping_worker.h"
#include "daemon/lifecycle/scan_session.h"
#include "daemon/systemd/notifier.h"
#include "diagnostics/health/health.h"
#include "diagnostics/history/history.h"
#include "diagnostics/metrics/metrics.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/gpio/gpio_lines.h"
#include "drivers/replay/replay.h"
#include "drivers/socketcan/socketcan_positions.h"
#include "drivers/v4l2/v4l2_camera.h"

namespace fs = std::filesystem;

namespace combwatch::daemon {
namespace {

using Clock = std::chrono::steady_clock;



// ---- configuration -> library options ----

ScanMeta LiveScanMeta(const DaemonConfig& c, int64_t start_ns, int64_t scan_number) {
  ScanMeta m;
  char stamp[32];
  const time_t secs = time_t(start_ns / 1000000000);
  struct tm tm_utc;
  gmtime_r(&secs, &tm_utc);
  std::strftime(stamp, sizeof stamp, "%Y%m%dT%H%M%SZ", &tm_utc);
  const std::string robot = c.labels.robot.empty() ? "robot" : c.labels.robot;
  m.scan_id = robot + (c.labels.side.empty() ? "" : "-" + c.labels.side) + "-" + stamp;
  if (scan_number >= 0) m.scan_id += "-" + std::to_string(scan_number);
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

struct Drivers {
  std::shared_ptr<drivers::Replay> replay;
  bool replay_camera = false;  // the frames come from the replay too (else: a live camera, replayed positions)
  std::unique_ptr<drivers::FrameSource> camera;
  std::unique_ptr<drivers::PositionSource> positions;
  std::unique_ptr<drivers::GpioLines> gpio;
};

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

// ---- events from the acquisition thread to the recorder ----

struct FrameEvent {
  drivers::CameraFrame frame;
  int64_t received_ns = 0;  // MonotonicNowNs() when the driver handed it over
};
struct BatchEvent {
  drivers::PositionBatch batch;
  int64_t received_ns = 0;
};
struct ControlEvent {
  drivers::ScanControlEvent control;
};
struct ParkEvent {  // SIGTERM: park the current scan
  std::string reason;
};
using Event = std::variant<FrameEvent, BatchEvent, ControlEvent, ParkEvent>;

// Bounded in frames (the large items); position batches and control always fit.
class EventQueue {
 public:
  explicit EventQueue(size_t max_frames) : max_frames_(max_frames) {}

  // False when the queue holds max_frames frames and `block` is false.
  bool Push(Event e, bool block, const std::atomic<bool>* stop = nullptr) {
    std::unique_lock<std::mutex> lock(mutex_);
    const bool is_frame = std::holds_alternative<FrameEvent>(e);
    if (is_frame && frames_ >= max_frames_) {
      if (!block) return false;
      space_.wait(lock, [&] { return frames_ < max_frames_ || (stop && stop->load()); });
      if (frames_ >= max_frames_) return false;
    }
    frames_ += is_frame;
    events_.push_back(std::move(e));
    ready_.notify_one();
    return true;
  }

  std::optional<Event> Pop(std::chrono::milliseconds timeout) {
    std::unique_lock<std::mutex> lock(mutex_);
    if (!ready_.wait_for(lock, timeout, [&] { return !events_.empty(); })) return std::nullopt;
    Event e = std::move(events_.front());
    events_.pop_front();
    if (std::holds_alternative<FrameEvent>(e)) {
      --frames_;
      space_.notify_all();
    }
    return e;
  }

  size_t size() const {
    std::lock_guard<std::mutex> lock(mutex_);
    return events_.size();
  }
  void WakeAll() {
    std::lock_guard<std::mutex> lock(mutex_);
    space_.notify_all();
    ready_.notify_all();
  }

 private:
  const size_t max_frames_;
  mutable std::mutex mutex_;
  std::condition_variable ready_, space_;
  std::deque<Event> events_;
  size_t frames_ = 0;
};

// ---- the daemon ----

class Daemon {
 public:
  Daemon(const DaemonOptions& options, Logger& log)
      : options_(options), config_(options.config), log_(log), events_(size_t(std::max(1, config_.diagnostics.queue_frames))) {
    thresholds_ = config_.health;
  }

  int Run();

 private:
  // Threads.
  void Acquisition();
  void Recorder();
  void Finisher();

  // Recorder helpers.
  void StartScan(const drivers::ScanControlEvent& control);
  void StopScan(bool interrupted, const std::string& reason);
  void HandOver(std::unique_ptr<ScanSession> session, bool interrupted, const std::string& reason);
  void StorageFailed(const std::string& what);
  void MarkStorageFailed(const std::string& what);
  bool StorageAcceptsWrites(std::string* why);
  void ReportClockSteps();

  // Acquisition helper: a CAN bus-off (an error frame of class bus_off) and
  // the first report after it, logged once each; Tick turns the state into
  // the positions component's health.
  void WatchBusOff(const drivers::PositionBatch& batch);
  // A scan's start or stop, for the camera's stall watch (its footprint from
  // the scan's metadata, as StartScan will record it).
  void WatchScanControl(const drivers::ScanControlEvent& control, FrameStallWatch* watch) const;
  // The positions source's fault for health ("" when none).
  void PositionsFault(int64_t now_ns, DriverState* positions);

  // Finisher helpers.
  void Conclude(std::unique_ptr<ScanSession> session, bool interrupted, const std::string& reason);
  void ApplyRetention();
  void RecoverPartialScans();
  void FlushHistory();

  // Health: every rule from what the daemon knows now (any thread).
  HealthReport EvaluateNow();
  // The best health-figure success ratio of this daemon's robot and side in
  // the history within success_drop_window_hours before end_ns (finisher thread).
  std::optional<double> RecentBestSuccess(int64_t end_ns, const std::string& except_scan_id, const ScanMeta& meta);
  // The last completed scan from the history, so that a restart does not
  // forget it (health, the per-scan gauges).
  void RestoreLastScan();

  // Main loop helpers.
  void Tick();
  void Reload();
  bool ReplayDone();
  void UpdateDriverMetrics();

  const DaemonOptions options_;
  DaemonConfig config_;
  Logger& log_;
  combwatch::HealthThresholds thresholds_;
  std::mutex thresholds_mutex_;

  fs::path state_dir_, scans_dir_, diagnostics_dir_, maps_dir_;
  Drivers drivers_;
  std::unique_ptr<MetricsExporter> metrics_;
  std::unique_ptr<HistoryDb> history_;
  std::mutex history_mutex_;
  struct PendingRecord {
    ScanRecord record;
    std::optional<Diagnosis> diagnosis;
    bool queue_job = false;
  };
  std::deque<PendingRecord> pending_records_;  // under history_mutex_
  bool history_retrying_ = false;
  std::unique_ptr<MappingQueueWorker> mapping_;
  std::shared_ptr<const OnnxHeatmapProvider> onnx_;
  Notifier notifier_;

  EventQueue events_;
  std::atomic<bool> stop_{false};
  std::atomic<bool> acquisition_done_{false};
  std::atomic<int64_t> heartbeat_acq_{0}, heartbeat_rec_{0};

  // Recorder state (recorder thread only).
  std::unique_ptr<ScanSession> session_;
  Clock::time_point last_frame_wall_ = Clock::now();
  // Recording stopped on a write error (recorder or finisher) until the disk
  // accepts writes again; checked at the next scan start.
  std::atomic<bool> storage_blocked_{false};

  // Finisher queue.
  struct Stopped {
    std::unique_ptr<ScanSession> session;
    bool interrupted = false;
    std::string reason;
  };
  std::mutex finish_mutex_;
  std::condition_variable finish_cv_;
  std::deque<Stopped> finish_queue_;
  std::atomic<int> finishing_{0};

  // Shared state for health (under state_mutex_).
  std::mutex state_mutex_;
  std::optional<ScanSummary> last_summary_;
  int64_t last_scan_completed_ns_ = 0;
  std::optional<double> recent_best_success_;
  int64_t started_ns_ = RealtimeNowNs();
  // The labels of every exported series and of the history's rows filter
  // (docs/metrics.md): [labels], else the first replayed scan's, else "unknown".
  std::string robot_ = "unknown", side_ = "unknown";
  DriverState camera_state_, positions_state_;
  bool storage_write_failed_ = false;
  std::string storage_error_;
  std::atomic<bool> scan_in_progress_{false};
  std::string current_scan_id_;

  // Driver statistics already exported (deltas go to the counters).
  drivers::CameraStats camera_exported_;
  drivers::CanStats can_exported_;
  std::mutex stats_mutex_;
  drivers::CameraStats camera_stats_;
  drivers::CanStats can_stats_;
  int64_t frames_dropped_backlog_ = 0, frames_dropped_no_scan_ = 0, frames_dropped_gap_ = 0;
  // Positions delivery (the acquisition thread writes, Tick reads).
  std::atomic<int64_t> last_report_received_ns_{0};  // MonotonicNowNs() of the last batch with reports
  std::atomic<int64_t> bus_off_since_ns_{0};         // wall time of the bus-off; 0 = on the bus
  int64_t bus_off_at_ns_ = 0;                        // acquisition only: the bus-off frame's timestamp
  int64_t exported_backlog_ = 0, exported_no_scan_ = 0, exported_gap_ = 0;
};

// ---------------------------------------------------------------------------
// Acquisition: camera, positions and GPIO in one thread and one order.

void Daemon::WatchScanControl(const drivers::ScanControlEvent& control, FrameStallWatch* watch) const {
  // A replay as fast as possible delivers a scan's reports ahead of its
  // frames: there is no silence to judge (nor a clock step to filter).
  const bool timed = !(drivers_.replay_camera && config_.replay.speed == 0);
  if (control.kind == drivers::ScanControlEvent::Kind::kStop || !timed) {
    watch->ScanStopped();
    return;
  }
  const ScanMeta meta = control.meta ? *control.meta : LiveScanMeta(config_, control.timestamp_ns, control.scan_number);
  const bool live_frames = control.meta && !drivers_.replay_camera;  // as StartScan sizes them
  const int width = live_frames ? config_.scan.image_width : meta.width;
  const int height = live_frames ? config_.scan.image_height : meta.height;
  *watch = FrameStallWatch(config_.camera.frame_timeout_ms,
                           FrameStallWatch::FootprintOf(width, height, meta.mm_to_px[0], meta.mm_to_px[3],
                                                        config_.diagnostics.row_change_fraction));
  watch->ScanStarted(control.timestamp_ns);
}

void Daemon::Acquisition() {
  auto& cam = *drivers_.camera;
  auto& pos = *drivers_.positions;
  const bool replay = drivers_.replay_camera;
  // A live source never waits for the recorder (frames dropped there are
  // counted); a replay is not real time and waits instead of dropping.
  const bool block = replay;
  bool cam_open = false, pos_open = false, gpio_open = false;
  Backoff cam_retry, pos_retry;
  bool cam_ever_opened = false;
  std::optional<uint64_t> last_frame_id;
  FrameStallWatch stall_watch(config_.camera.frame_timeout_ms, {});
  auto set_state = [&](DriverState& s, bool up) {
    std::lock_guard<std::mutex> lock(state_mutex_);
    if (s.up != up && !up) s.down_since_ns = RealtimeNowNs();
    s.up = up;
  };
  if (drivers_.gpio) {
    if (Status st = drivers_.gpio->Open(); st) gpio_open = true;
    else log_.Error("gpio", "cannot open: " + st.error().message);
    if (metrics_) metrics_->SetDriverUp("gpio", gpio_open);
  }
  while (!stop_) {
    heartbeat_acq_ = RealtimeNowNs();
    const auto now = Clock::now();
    // One rule for both sources: try when due, back off on failure, report the state.
    auto reopen = [&](auto& source, const char* component, Backoff& retry, DriverState& state) {
      if (!retry.Due(now)) return false;
      const Status st = source.Open();
      if (st) {
        retry.Succeeded();
        log_.Info(component, source.Name() + " open");
      } else {
        log_.Warn(component, "cannot open " + source.Name() + ": " + st.error().message);
        retry.Failed(now);
      }
      set_state(state, bool(st));
      if (metrics_) metrics_->SetDriverUp(component, bool(st));
      return bool(st);
    };
    if (!pos_open) pos_open = reopen(pos, "positions", pos_retry, positions_state_);
    if (!cam_open && (cam_open = reopen(cam, "camera", cam_retry, camera_state_))) {
      if (cam_ever_opened && metrics_) metrics_->AddCameraReconnects(1);
      cam_ever_opened = true;
    }

    // Positions and GPIO first: whatever brackets the next frame is queued before it.
    if (pos_open) {
      drivers::PositionBatch batch;
      const Status read = pos.Read(&batch);
      const int64_t received_ns = MonotonicNowNs();
      if (Status st = read; !st) {
        log_.Error("positions", pos.Name() + " lost: " + st.error().message);
        pos.Close();
        pos_open = false;
        set_state(positions_state_, false);
        if (metrics_) metrics_->SetDriverUp("positions", false);
        pos_retry.Lost(Clock::now());
      }
      // A batch may end one scan and start the next: deliver it in the order
      // the source saw it, reports and lines up to each control event first.
      size_t r0 = 0, l0 = 0;
      std::optional<FrameStallWatch::Stall> camera_stalled;
      auto push_slice = [&](size_t r1, size_t l1) {
        r1 = std::clamp(r1, r0, batch.reports.size());
        l1 = std::clamp(l1, l0, batch.candump_lines.size());
        if (r1 == r0 && l1 == l0) return;
        drivers::PositionBatch slice;
        slice.reports.assign(batch.reports.begin() + long(r0), batch.reports.begin() + long(r1));
        for (const auto& report : slice.reports) {
          if (auto stall = stall_watch.Report(report.timestamp_ns, report.x_mm, report.y_mm)) camera_stalled = stall;
        }
        slice.candump_lines.assign(batch.candump_lines.begin() + long(l0), batch.candump_lines.begin() + long(l1));
        events_.Push(BatchEvent{std::move(slice), received_ns}, true);
        r0 = r1;
        l0 = l1;
      };
      WatchBusOff(batch);
      if (!batch.reports.empty()) last_report_received_ns_ = received_ns;
      for (auto& c : batch.control) {
        push_slice(c.report_index, c.line_index);
        WatchScanControl(c, &stall_watch);
        events_.Push(ControlEvent{c}, true);
      }
      push_slice(batch.reports.size(), batch.candump_lines.size());
      if (camera_stalled && cam_open) {
        log_.Warn("camera", cam.Name() + ": " + camera_stalled->ToString() + " (camera.frame_timeout_ms = " +
                                std::to_string(config_.camera.frame_timeout_ms) + "): stalled, reopening it");
        if (metrics_) metrics_->AddCameraStalls(1);
        cam.Close();
        cam_open = false;
        set_state(camera_state_, false);
        if (metrics_) metrics_->SetDriverUp("camera", false);
        cam_retry.Lost(Clock::now());
      }
    }
    if (gpio_open) {
      auto edges = drivers_.gpio->ReadEvents();
      if (edges.ok()) {
        for (auto& c : *edges) {
          WatchScanControl(c, &stall_watch);
          events_.Push(ControlEvent{c}, true);
        }
      } else {
        log_.Error("gpio", edges.error().message);
      }
    }
    if (cam_open) {
      auto grabbed = cam.Grab(replay ? 5 : 20);
      const int64_t received_ns = MonotonicNowNs();
      if (!grabbed.ok()) {
        log_.Error("camera", cam.Name() + " lost: " + grabbed.error().message + "; reconnecting");
        cam.Close();
        cam_open = false;
        set_state(camera_state_, false);
        if (metrics_) metrics_->SetDriverUp("camera", false);
        cam_retry.Lost(Clock::now());
      } else if (*grabbed) {
        drivers::CameraFrame& f = **grabbed;
        if (last_frame_id && f.frame_id > *last_frame_id + 1) {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          frames_dropped_gap_ += int64_t(f.frame_id - *last_frame_id - 1);
        }
        last_frame_id = f.frame_id;
        stall_watch.Frame(f.timestamp_ns);
        if (metrics_) metrics_->AddFrames(1);
        if (!events_.Push(FrameEvent{std::move(f), received_ns}, block, &stop_)) {
          std::lock_guard<std::mutex> lock(stats_mutex_);
          ++frames_dropped_backlog_;
        }
      }
    } else {
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    {
      std::lock_guard<std::mutex> lock(stats_mutex_);
      camera_stats_ = cam.Stats();
      can_stats_ = pos.Stats();
    }
    // The replay is over once its positions are (and its frames, when it plays them).
    if (drivers_.replay && pos.Exhausted() && (!replay || cam.Exhausted())) break;
  }
  acquisition_done_ = true;
  if (drivers_.gpio && gpio_open) {
    (void)drivers_.gpio->SetFault(false);
  }
}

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

// ---------------------------------------------------------------------------
// Finisher: everything that happens once a scan stopped.

void Daemon::Finisher() {
  for (;;) {
    Stopped s;
    {
      std::unique_lock<std::mutex> lock(finish_mutex_);
      // Wakes every second to retry history rows the database did not take
      // (never on the main loop: a locked database must not starve the watchdog).
      if (!finish_cv_.wait_for(lock, std::chrono::seconds(1),
                               [&] { return !finish_queue_.empty() || (stop_ && finishing_ == 0); })) {
        lock.unlock();
        FlushHistory();
        continue;
      }
      if (finish_queue_.empty()) {
        lock.unlock();
        FlushHistory();
        return;
      }
      s = std::move(finish_queue_.front());
      finish_queue_.pop_front();
    }
    Conclude(std::move(s.session), s.interrupted, s.reason);
    --finishing_;
    finish_cv_.notify_all();
  }
}

void Daemon::Conclude(std::unique_ptr<ScanSession> session, bool interrupted, const std::string& reason) {
  const std::string scan_id = session->meta().scan_id;
  const ScanMeta meta = session->meta();
  Result<SessionOutcome> outcome = interrupted ? session->Interrupt(reason) : session->Finish();
  session.reset();
  if (!outcome.ok()) {
    log_.Error("storage", "scan could not be closed: " + outcome.error().message +
                              "; recording stops until the disk accepts writes again", scan_id);
    MarkStorageFailed(outcome.error().message);
    if (metrics_) metrics_->CountScan(ScanOutcome::kFailed);
    return;
  }
  const SessionOutcome& o = *outcome;
  if (!o.marker_error.empty()) log_.Warn("storage", o.marker_error + " (the scan stays .partial)", scan_id);
  if (o.counters.frames_recorded == 0) {
    log_.Warn("recorder", "scan ended without a frame; nothing kept", scan_id);
    if (metrics_) metrics_->CountScan(ScanOutcome::kFailed);
    return;
  }
  const double duration_s = double(o.last_frame_ns - o.first_frame_ns) * 1e-9;
  const int64_t completed_ns = RealtimeNowNs();
  if (metrics_ && o.skipped_pairs) metrics_->AddPairsSkipped(int64_t(o.skipped_pairs));

  ScanRecord rec;
  rec.scan_id = scan_id;
  rec.robot = meta.robot;
  rec.side = meta.side;
  rec.start_ns = o.first_frame_ns;
  rec.end_ns = o.last_frame_ns;
  rec.frames = o.counters.frames_recorded;
  rec.spool_dir = o.dir.string();
  if (auto bytes = DirectoryBytes(o.dir); bytes.ok()) rec.spool_bytes = *bytes;
  rec.outcome = interrupted ? ScanOutcome::kInterrupted : ScanOutcome::kComplete;

  if (o.diagnosis) {
    const Diagnosis& d = *o.diagnosis;
    // diagnostics.json beside the spool, the same file `combwatch diagnose` writes.
    const fs::path out = diagnostics_dir_ / scan_id;
    std::error_code ec;
    fs::create_directories(out, ec);
    if (Status st = WriteFileAtomically(out / "diagnostics.json", ToJson(d).dump(1) + "\n"); !st) {
      log_.Error("storage", st.error().message + "; the scan itself is recorded", scan_id);
      MarkStorageFailed(st.error().message);
    }
    for (const auto& issue : d.issues) log_.Warn("scan", issue.ToString(), scan_id);
    if ((!meta.robot.empty() && meta.robot != robot_) || (!meta.side.empty() && meta.side != side_)) {
      log_.Warn("metrics", "scan.json names robot \"" + meta.robot + "\" side \"" + meta.side +
                               "\"; exported under this daemon's robot \"" + robot_ + "\" side \"" + side_ +
                               "\" (set [labels] to choose)", scan_id);
    }
    if (metrics_) metrics_->PublishScan(d, duration_s, completed_ns, ScanOutcome::kComplete);
    const std::optional<double> best = RecentBestSuccess(o.last_frame_ns, scan_id, meta);
    std::lock_guard<std::mutex> lock(state_mutex_);
    last_summary_ = d.summary;
    last_scan_completed_ns_ = completed_ns;
    recent_best_success_ = best;
    log_.Info("diagnostics",
              "scan diagnosed: " + std::to_string(d.summary.frames) + " frames, " + std::to_string(d.summary.pairs) +
                  " adjacent pairs, success " + std::to_string(d.summary.success_ratio) + ", correction median " +
                  std::to_string(d.summary.correction_norm.median) + " px",
              scan_id);
  } else if (metrics_) {
    metrics_->CountScan(ScanOutcome::kInterrupted);
    log_.Warn("recorder", "scan parked as interrupted (" + reason + "): " + o.dir.string(), scan_id);
  }
  // The verdict as of this scan's end goes into its history row (and out at
  // once, not at the next tick), so the history and the alerts agree.
  const HealthReport verdict = EvaluateNow();
  if (metrics_) metrics_->PublishHealth(verdict);
  rec.health = verdict.Summary();
  rec.worst_health = ComponentStatusName(verdict.Worst());

  if (metrics_ && o.counters.frames_rejected)
    metrics_->AddFramesDropped("wrong_format", o.counters.frames_rejected);
  if (o.counters.frames_unpositioned)
    log_.Warn("recorder", std::to_string(o.counters.frames_unpositioned) +
                              " frame(s) without bracketing position reports: recorded, not registered", scan_id);
  if (o.counters.positions_rejected)
    log_.Warn("recorder", std::to_string(o.counters.positions_rejected) +
                              " position report(s) duplicated, out of order or not finite: left out", scan_id);

  PendingRecord pending{std::move(rec), o.diagnosis, !interrupted && config_.mapping.backend != MappingBackend::kNone};
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    pending_records_.push_back(std::move(pending));
  }
  FlushHistory();
  ApplyRetention();
}

std::optional<double> Daemon::RecentBestSuccess(int64_t end_ns, const std::string& except_scan_id,
                                                const ScanMeta& meta) {
  if (!history_) return std::nullopt;
  double window_h;
  {
    std::lock_guard<std::mutex> lock(thresholds_mutex_);
    window_h = thresholds_.success_drop_window_hours;
  }
  const int64_t from_ns = end_ns - int64_t(window_h * 3600e9);
  HistoryQuery q;
  q.robot = meta.robot;
  q.side = meta.side;
  q.last = 5000;  // a scan every minute for three days and a half
  std::lock_guard<std::mutex> lock(history_mutex_);
  auto scans = history_->Scans(q);
  if (!scans.ok()) {
    log_.Warn("history", "recent scans unreadable, no success-drop verdict: " + scans.error().message, except_scan_id);
    return std::nullopt;
  }
  std::optional<double> best;
  for (const ScanRecord& r : *scans) {
    if (r.scan_id == except_scan_id || !r.has_summary || r.outcome != ScanOutcome::kComplete) continue;
    if (r.end_ns < from_ns || r.end_ns > end_ns) continue;
    const ScanSummary& s = r.summary;
    const double ratio = s.visible_pairs > 0 ? s.success_ratio_visible : s.success_ratio;
    if (s.pairs == 0 || !std::isfinite(ratio)) continue;
    if (!best || ratio > *best) best = ratio;
  }
  return best;
}

void Daemon::RestoreLastScan() {
  if (!history_) return;
  HistoryQuery q;
  q.robot = config_.labels.robot;  // empty: any
  q.side = config_.labels.side;
  q.last = 200;
  std::optional<ScanRecord> last;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto scans = history_->Scans(q);
    if (!scans.ok()) {
      log_.Warn("history", "cannot read the last scan back: " + scans.error().message);
      return;
    }
    for (auto it = scans->rbegin(); it != scans->rend() && !last; ++it) {
      if (it->has_summary && it->outcome == ScanOutcome::kComplete) last = *it;
    }
  }
  if (!last) return;
  // The row keeps the recording's end, not the diagnosis' (seconds later);
  // one from "the future" (a clock set back since) counts as just ended.
  const int64_t completed_ns = std::min(last->end_ns, RealtimeNowNs());
  const double duration_s = double(last->end_ns - last->start_ns) * 1e-9;
  if (metrics_) metrics_->RestoreScan(last->summary, duration_s, completed_ns);
  ScanMeta meta;
  meta.robot = last->robot;
  meta.side = last->side;
  const std::optional<double> best = RecentBestSuccess(last->end_ns, last->scan_id, meta);
  std::lock_guard<std::mutex> state(state_mutex_);
  last_summary_ = last->summary;
  last_scan_completed_ns_ = completed_ns;
  recent_best_success_ = best;
  log_.Info("history", "last completed scan " + last->scan_id + " read back from the history", last->scan_id);
}

// Writes the scans the history has not taken yet (busy, locked, full disk):
// they are kept and retried on every tick, in order, never dropped.
void Daemon::FlushHistory() {
  if (!history_) return;
  bool queued = false;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    while (!pending_records_.empty()) {
      PendingRecord& p = pending_records_.front();
      // The scan's row and its mapping job commit together: a kill between
      // two transactions would lose the job for good.
      const HistoryDb::JobRequest job{MappingBackendName(config_.mapping.backend),
                                      (maps_dir_ / p.record.scan_id).string(), RealtimeNowNs()};
      Status st = history_->RecordScan(p.record, p.diagnosis ? &*p.diagnosis : nullptr, p.queue_job ? &job : nullptr);
      if (!st) {
        if (!history_retrying_) log_.Error("history", st.error().message + "; will retry", p.record.scan_id);
        history_retrying_ = true;
        return;
      }
      if (history_retrying_) log_.Info("history", "history write succeeded after retrying", p.record.scan_id);
      history_retrying_ = false;
      queued = queued || p.queue_job;
      pending_records_.pop_front();
    }
  }
  if (queued && mapping_) mapping_->Wake();
}

void Daemon::ApplyRetention() {
  if (!history_) return;
  std::lock_guard<std::mutex> lock(history_mutex_);
  auto entries = history_->RetentionCandidates();
  if (!entries.ok()) {
    log_.Error("retention", entries.error().message);
    return;
  }
  int64_t total = 0;
  for (const auto& e : *entries) total += e.spool_bytes;
  size_t count = entries->size();
  const int keep = config_.retention.keep_scans;
  const double max_bytes = config_.retention.max_gb * 1e9;
  for (const auto& e : *entries) {  // oldest first
    const bool over_count = keep > 0 && count > size_t(keep);
    const bool over_size = max_bytes > 0 && double(total) > max_bytes;
    if (!over_count && !over_size) break;
    if (e.job_pending) continue;  // never a scan whose mapping job is still to run
    std::error_code ec;
    const fs::path dir(e.spool_dir);
    // Only ever inside our own spool.
    if (dir.parent_path().lexically_normal() != scans_dir_.lexically_normal()) continue;
    fs::remove_all(dir, ec);
    if (ec) {
      log_.Error("retention", "cannot remove " + e.spool_dir + ": " + ec.message(), e.scan_id);
      continue;
    }
    (void)history_->MarkSpoolRemoved(e.scan_id);
    log_.Info("retention", "removed " + e.spool_dir, e.scan_id);
    total -= e.spool_bytes;
    --count;
  }
}

// Scans a previous run left `.partial` (crash, power loss, SIGKILL): kept as
// they are, marked interrupted, and recorded once in the history.
void Daemon::RecoverPartialScans() {
  std::error_code ec;
  if (!fs::is_directory(scans_dir_, ec)) return;
  for (const auto& entry : fs::directory_iterator(scans_dir_, ec)) {
    const std::string name = entry.path().filename().string();
    const std::string suffix = ".partial";
    if (!entry.is_directory() || name.size() <= suffix.size() ||
        name.compare(name.size() - suffix.size(), suffix.size(), suffix) != 0)
      continue;
    const std::string scan_id = name.substr(0, name.size() - suffix.size());
    if (!fs::exists(entry.path() / "interrupted", ec)) {
      if (Status st = WriteFileAtomically(entry.path() / "interrupted",
                                          "the daemon stopped without closing the scan (crash or power loss)\n");
          !st) {
        log_.Warn("storage", "cannot mark the interrupted scan: " + st.error().message, scan_id);
      }
    }
    if (!history_) continue;
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto known = history_->FindScan(scan_id);
    if (known.ok() && *known) continue;
    ScanRecord rec;
    rec.scan_id = scan_id;
    rec.outcome = ScanOutcome::kInterrupted;
    rec.spool_dir = entry.path().string();
    if (auto scan = LoadScan(entry.path()); scan.ok()) {
      rec.robot = scan->meta.robot;
      rec.side = scan->meta.side;
      rec.frames = int64_t(scan->frames.size());
      if (!scan->frames.empty()) {
        rec.start_ns = scan->frames.front().timestamp_ns;
        rec.end_ns = scan->frames.back().timestamp_ns;
      }
    }
    if (auto bytes = DirectoryBytes(entry.path()); bytes.ok()) rec.spool_bytes = *bytes;
    if (Status st = history_->RecordScan(rec); !st) log_.Error("history", st.error().message, scan_id);
    else log_.Warn("recorder", "found an unfinished scan from a previous run; recorded as interrupted", scan_id);
    if (metrics_) metrics_->CountScan(ScanOutcome::kInterrupted);
  }
}

// ---------------------------------------------------------------------------
// Main loop.

void Daemon::WatchBusOff(const drivers::PositionBatch& batch) {
  static const uint32_t kBusOff = *CanErrorClassBit("bus_off");
  int64_t bus_off_ns = -1;
  for (const drivers::CanErrorEvent& e : batch.can_errors) {
    if (e.classes & kBusOff) bus_off_ns = std::max(bus_off_ns, e.timestamp_ns);
  }
  if (bus_off_ns >= 0) {
    if (bus_off_since_ns_ == 0) {
      bus_off_since_ns_ = RealtimeNowNs();
      log_.Warn("positions", "CAN bus-off: the controller left the bus; no position reports until it restarts "
                             "(frames meanwhile are recorded, positioned across the gap)");
    }
    bus_off_at_ns_ = std::max(bus_off_at_ns_, bus_off_ns);
  }
  if (bus_off_since_ns_ == 0) return;
  for (const auto& r : batch.reports) {
    if (r.timestamp_ns <= bus_off_at_ns_) continue;
    char what[120];
    std::snprintf(what, sizeof what, "position reports again, %.3f s (report time) after the CAN bus-off",
                  double(r.timestamp_ns - bus_off_at_ns_) * 1e-9);
    log_.Info("positions", what);
    bus_off_since_ns_ = 0;
    return;
  }
}

void Daemon::PositionsFault(int64_t now_ns, DriverState* positions) {
  if (!positions->up) return;
  if (const int64_t since = bus_off_since_ns_; since != 0) {
    positions->fault = "CAN bus-off";
    positions->fault_since_ns = since;
    return;
  }
  // Silence during a scan, where reports arrive in real time (not a replay as fast as possible).
  const int64_t last = last_report_received_ns_;
  if (!scan_in_progress_ || last == 0 || (drivers_.replay && config_.replay.speed == 0)) return;
  const double period_s = 1.0 / config_.positions.rate_hz / (drivers_.replay ? config_.replay.speed : 1.0);
  const double silent_s = double(MonotonicNowNs() - last) * 1e-9;
  if (silent_s <= 10 * period_s) return;
  char what[120];
  std::snprintf(what, sizeof what, "no position report during a scan (expected %g Hz)", config_.positions.rate_hz);
  positions->fault = what;
  positions->fault_since_ns = now_ns - int64_t(silent_s * 1e9);
}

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
    in.storage_write_failed = storage_write_failed_;
    in.storage_error = storage_error_;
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
  if (options_.wait_for_mapping && mapping_ && mapping_->QueueDepth() != 0) return false;
  return true;
}

int Daemon::Run() {
  state_dir_ = config_.daemon.state_dir;
  scans_dir_ = state_dir_ / "scans";
  diagnostics_dir_ = state_dir_ / "diagnostics";
  maps_dir_ = state_dir_ / "maps";
  std::error_code ec;
  for (const auto& d : {scans_dir_, diagnostics_dir_, maps_dir_}) {
    fs::create_directories(d, ec);
    if (ec) {
      log_.Error("daemon", "cannot create " + d.string() + ": " + ec.message());
      return 1;
    }
  }

  // Signals arrive through a signalfd in the main loop only.
  sigset_t mask;
  sigemptyset(&mask);
  sigaddset(&mask, SIGTERM);
  sigaddset(&mask, SIGINT);
  sigaddset(&mask, SIGHUP);
  pthread_sigmask(SIG_BLOCK, &mask, nullptr);
  const int sfd = signalfd(-1, &mask, SFD_CLOEXEC | SFD_NONBLOCK);
  if (sfd < 0) {
    log_.Error("daemon", std::string("signalfd: ") + std::strerror(errno));
    return 1;
  }

  auto drivers = MakeDrivers(config_, options_.replay_faults, options_.replay_gap_ms);
  if (!drivers.ok()) {
    log_.Error("drivers", drivers.error().message);
    close(sfd);
    return 1;
  }
  drivers_ = std::move(drivers).value();
  if (drivers_.replay) {
    for (const auto& issue : drivers_.replay->Issues()) log_.Warn("replay", issue);
  }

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

  MetricsOptions mo;
  mo.bind = config_.metrics.bind;
  mo.build_version = options_.version;
  mo.robot = robot_;
  mo.side = side_;
  auto metrics = MetricsExporter::Create(mo);
  if (!metrics.ok()) {
    log_.Error("metrics", "cannot serve metrics on " + config_.metrics.bind + ": " + metrics.error().message);
    close(sfd);
    return 1;
  }
  metrics_ = std::move(metrics).value();
  metrics_->PublishThresholds(thresholds_);
  log_.Info("metrics", "serving /metrics on " + metrics_->address() + " as robot \"" + robot_ + "\" side \"" +
                           side_ + "\"");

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
    history_ = std::move(history).value();
    if (history_->recovered_jobs() > 0)
      log_.Warn("mapping", std::to_string(history_->recovered_jobs()) + " mapping job(s) left running by a previous run queued again");
  }
  RecoverPartialScans();
  RestoreLastScan();

  if (config_.diagnostics.heatmaps == HeatmapSource::kOnnx) {
    DiagnoseOptions d = config_.diagnostics.ToDiagnoseOptions();
    auto onnx = OnnxHeatmapProvider::Create(d.onnx);
    if (!onnx.ok()) {
      log_.Error("diagnostics", "bee detector: " + onnx.error().message);
      close(sfd);
      return 1;
    }
    onnx_ = std::move(onnx).value();
  }

  {
    std::lock_guard<std::mutex> lock(state_mutex_);
    camera_state_.down_since_ns = positions_state_.down_since_ns = RealtimeNowNs();
  }

  if (history_ && config_.mapping.backend == MappingBackend::kLocal) {
    MappingWorkerOptions wo;
    wo.command = config_.mapping.command;
    wo.extra_args = config_.mapping.extra_args;
    wo.nice = config_.mapping.nice;
    auto* hist = history_.get();
    auto* m = metrics_.get();
    mapping_ = std::make_unique<MappingWorker>(wo, *hist, history_mutex_, log_, [m](bool ok) {
      m->CountMappingJob(ok ? MappingOutcome::kDone : MappingOutcome::kFailed);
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
    auto* m = metrics_.get();
    mapping_ = std::make_unique<SlurmMappingWorker>(so, *history_, history_mutex_, log_, [m](bool ok) {
      m->CountMappingJob(ok ? MappingOutcome::kDone : MappingOutcome::kFailed);
    });
  }

  std::thread recorder([this] { Recorder(); });
  std::thread finisher([this] { Finisher(); });
  std::thread acquisition([this] { Acquisition(); });
  if (mapping_) mapping_->Start();

  (void)notifier_.Ready("serving metrics on " + metrics_->address());
  log_.Info("daemon", "ready");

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

}  // namespace

int RunDaemon(const DaemonOptions& options, Logger& log) {
  Daemon d(options, log);
  return d.Run();
}

}  // namespace combwatch::daemon
