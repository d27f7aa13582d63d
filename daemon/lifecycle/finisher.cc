// The finisher thread: a stopped scan's diagnosis, history row, mapping job;
// retention and the recovery of partial scans.
#include "daemon/lifecycle/daemon_impl.h"
#include "daemon/lifecycle/report_pages.h"

namespace combwatch::daemon::detail {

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
  if (o.diagnosis) WriteScanReport(*o.diagnosis, rec);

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

// The operator's page of the scan (docs/report.md) beside its
// diagnostics.json: the verdict just recorded, the history's trend of this
// robot and side with this scan last. A page that cannot be written is
// logged; the scan and its figures are not affected.
bool Daemon::WriteScanReport(const Diagnosis& diagnosis, const ScanRecord& record, const fs::path& map_dir) {
  if (options_.report_plots_dir.empty()) return false;
  auto scan = LoadScan(record.spool_dir);
  if (!scan.ok()) {
    log_.Warn("report", "no report: " + scan.error().message, record.scan_id);
    return false;
  }
  ReportInputs in;
  in.scan = &*scan;
  in.diagnosis = &diagnosis;
  std::error_code ec;
  if (!map_dir.empty()) {
    // The map's poses and its preview (copied into the report), and a link
    // to its viewer, served under /maps/ beside the reports.
    if (fs::is_regular_file(map_dir / "index.html", ec)) in.mosaic_href = MapLink(map_dir.filename().string());
    if (auto table = ReadPoseCsv(map_dir / "poses.csv"); table.ok()) {
      in.map_poses = table->poses;
      in.map_label = "the mapping job's poses.csv";
    } else {
      log_.Warn("report", "the report stays on odometry: " + table.error().message, record.scan_id);
    }
    if (auto preview = ReadMosaicPreview(map_dir); preview.ok()) {
      in.preview = *preview;
    } else {
      log_.Warn("report", "the report has no mosaic: " + preview.error().message, record.scan_id);
    }
  }
  // The rolling fused map of this robot and side (mapping.fuse_last), once one has been written.
  if (const std::string fused = daemon::FusedFolderName(record.robot, record.side);
      config_.mapping.fuse_last >= 2 && fs::is_regular_file(maps_dir_ / fused / "index.html", ec))
    in.fused_href = MapLink(fused);
  in.recorded_health = record.health;
  in.row_change_fraction = config_.diagnostics.row_change_fraction;
  {
    std::lock_guard<std::mutex> lock(thresholds_mutex_);
    in.thresholds = thresholds_;
  }
  if (history_) {
    HistoryQuery q;
    q.robot = record.robot;
    q.side = record.side;
    q.last = 29;
    q.complete_with_summary = true;
    q.to_ns = record.end_ns;
    std::lock_guard<std::mutex> lock(history_mutex_);
    if (auto rows = history_->Scans(q); rows.ok()) {
      for (const ScanRecord& r : *rows) {
        if (r.scan_id != record.scan_id) in.trend.push_back(TrendPointOf(r.scan_id, r.end_ns, r.summary, r.worst_health));
      }
    }
  }
  in.trend.push_back(TrendPointOf(record.scan_id, record.end_ns, diagnosis.summary, record.worst_health));
  std::vector<std::string> warnings;
  const Status st = WriteReport(in, diagnostics_dir_ / record.scan_id, options_.report_plots_dir, &warnings);
  for (const std::string& w : warnings) log_.Warn("report", w, record.scan_id);
  if (!st) {
    log_.Warn("report", "no report: " + st.error().message, record.scan_id);
    return false;
  }
  return true;
}

void Daemon::RedrawReportOnMap(const MappingJob& job) {
  if (options_.report_plots_dir.empty()) return;
  std::optional<ScanRecord> record;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    if (!history_) return;
    auto found = history_->FindScan(job.scan_id);
    if (!found.ok() || !*found) return;
    record = **found;
  }
  auto diagnosis = ReadDiagnosisFile(diagnostics_dir_ / job.scan_id / "diagnostics.json");
  if (!diagnosis.ok()) {
    log_.Warn("report", "not redrawn on the map: " + diagnosis.error().message, job.scan_id);
    return;
  }
  if (WriteScanReport(*diagnosis, *record, job.output_dir))
    log_.Info("report", "report redrawn on the map: " + (diagnostics_dir_ / job.scan_id / "index.html").string(),
              job.scan_id);
}

std::optional<double> Daemon::RecentBestSuccess(int64_t end_ns, const std::string& except_scan_id,
                                                const ScanMeta& meta) {
  if (!history_) return std::nullopt;
  double window_h;
  {
    std::lock_guard<std::mutex> lock(thresholds_mutex_);
    window_h = thresholds_.success_drop_window_hours;
  }
  HistoryQuery q;
  q.robot = meta.robot;
  q.side = meta.side;
  q.from_ns = end_ns - int64_t(window_h * 3600e9);
  q.to_ns = end_ns;
  q.complete_with_summary = true;
  std::lock_guard<std::mutex> lock(history_mutex_);
  auto scans = history_->Scans(q);
  if (!scans.ok()) {
    log_.Warn("history", "recent scans unreadable, no success-drop verdict: " + scans.error().message, except_scan_id);
    return std::nullopt;
  }
  std::optional<double> best;
  for (const ScanRecord& r : *scans) {
    if (r.scan_id == except_scan_id) continue;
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
  q.last = 1;
  q.complete_with_summary = true;
  std::optional<ScanRecord> last;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto scans = history_->Scans(q);
    if (!scans.ok()) {
      log_.Warn("history", "cannot read the last scan back: " + scans.error().message);
      return;
    }
    if (!scans->empty()) last = scans->back();
  }
  if (!last) return;
  // The row keeps the recording's end, not the diagnosis' (seconds later);
  // one from "the future" (a clock set back since) counts as just ended.
  const int64_t completed_ns = std::min(last->end_ns, RealtimeNowNs());
  const double duration_s = double(last->end_ns - last->start_ns) * 1e-9;
  if (metrics_) metrics_->RestoreScan(last->scan_id, last->summary, duration_s, completed_ns);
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
  std::optional<std::string> failing;  // set: the write failed with this; empty optional: all written
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    while (!pending_records_.empty() && !failing) {
      PendingRecord& p = pending_records_.front();
      // The scan's row and its mapping job commit together: a kill between
      // two transactions would lose the job for good.
      const HistoryDb::JobRequest job{MappingBackendName(config_.mapping.backend),
                                      (maps_dir_ / p.record.scan_id).string(), RealtimeNowNs()};
      Status st = history_->RecordScan(p.record, p.diagnosis ? &*p.diagnosis : nullptr, p.queue_job ? &job : nullptr);
      if (!st) {
        if (!history_retrying_) log_.Error("history", st.error().message + "; will retry", p.record.scan_id);
        history_retrying_ = true;
        failing = "history: " + st.error().message;
        break;
      }
      if (history_retrying_) log_.Info("history", "history write succeeded after retrying", p.record.scan_id);
      history_retrying_ = false;
      queued = queued || p.queue_job;
      pending_records_.pop_front();
    }
  }
  {
    // A history that refuses writes is a storage write fault (storage_write)
    // while it lasts; the rows wait in memory meanwhile.
    std::lock_guard<std::mutex> lock(state_mutex_);
    history_write_error_ = failing.value_or("");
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

}  // namespace combwatch::daemon::detail
