// The daemon's internals, shared by its thread files (daemon/lifecycle,
// private to combwatch_lifecycle; RunDaemon in daemon.h is the interface):
//   daemon.cc       construction, the main loop (signals, ticks, reload, health), Run
//   acquisition.cc  the acquisition thread: camera, positions, GPIO, their faults
//   recorder.cc     the recorder thread: the current scan and its storage
//   finisher.cc     the finisher thread: diagnosis results, history, retention, recovery
#pragma once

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
#include "diagnostics/report/report.h"
#include "drivers/aravis/aravis_camera.h"
#include "drivers/gpio/gpio_lines.h"
#include "drivers/replay/replay.h"
#include "drivers/socketcan/socketcan_positions.h"
#include "drivers/v4l2/v4l2_camera.h"

namespace combwatch::daemon::detail {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;

// The metadata of a live scan (no recorded scan.json): id from the labels
// and the start time, sizes and odometry scale from the config.
ScanMeta LiveScanMeta(const DaemonConfig& c, int64_t start_ns, int64_t scan_number);

struct Drivers {
  std::shared_ptr<drivers::Replay> replay;
  bool replay_camera = false;  // the frames come from the replay too (else: a live camera, replayed positions)
  std::unique_ptr<drivers::FrameSource> camera;
  std::unique_ptr<drivers::PositionSource> positions;
  std::unique_ptr<drivers::GpioLines> gpio;
};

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

  // The endpoint goes first: its server threads read the history (the
  // /scans/ index), which is declared after it and would die before it.
  ~Daemon() { metrics_.reset(); }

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
  // The scan's report; with `map_dir` (a finished mapping job) footprints
  // from its poses over its mosaic preview.
  // True when the page was written (a failure is logged).
  bool WriteScanReport(const Diagnosis& diagnosis, const ScanRecord& record, const fs::path& map_dir = {});
  // After a mapping job: the scan's report again, on the map (worker thread).
  void RedrawReportOnMap(const MappingJob& job);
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

  // Start-up (Run's steps; false: logged, the daemon exits 1).
  bool CreateStateDirectories();
  int BlockSignals();  // the signalfd, -1 on failure
  bool OpenDrivers();
  void ChooseLabels();
  bool ServeMetrics();
  void OpenHistory();
  bool LoadBeeDetector();
  void StartMappingWorker();
  FusedMapOptions FusedMapOptionsOf();
  void MainLoop(int sfd);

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
  std::string history_write_error_;  // under state_mutex_: the failing history write, "" when none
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


}  // namespace combwatch::daemon::detail
