// The acquisition thread: camera, positions and GPIO in one loop and one order.
#include "daemon/lifecycle/daemon_impl.h"

namespace combwatch::daemon::detail {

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

}  // namespace combwatch::daemon::detail
