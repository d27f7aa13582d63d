// MetricsExporter: the daemon's Prometheus endpoint (prometheus-cpp, pull).
//
// Create() binds an HTTP server (civetweb, the server prometheus-cpp's pull
// exposer uses) to "HOST:PORT" (port 0 = an ephemeral port; port() tells
// which) and serves the text exposition at GET /metrics (a query string is
// ignored), plus the PageRoute prefixes of the options. One request filter
// routes every request before civetweb's own routing, which would otherwise
// answer /metricsx or /metrics/x too (prefix match) and 404 some methods:
// every other path answers 404, every other method on /metrics (HEAD, POST,
// PUT, ...) 405 with Allow: GET. Nothing a client sends changes state. Bind
// failures come back as an Error, never as an exception. Destruction takes up
// to ~2 s (civetweb's master thread polls its sockets in 2 s quanta).
//
// Every series carries the same labels `robot` and `side`:
// MetricsOptions::robot / side, the daemon's (its [labels]). A scan whose
// scan.json names another robot or side is exported under the daemon's
// labels all the same (the daemon logs the mismatch): one daemon, one set of
// series, so joins in alert rules and dashboards never split. Label values
// that come from outside (drop reasons, CAN error classes, driver names) are
// reduced to [a-z0-9_] and capped at kMaxLabelValues distinct values per
// metric (further ones count as "other"): no unbounded labels. Every label
// value of a known set (drop reasons, CAN error classes, scan and mapping
// outcomes, clock-step streams, components, health rules and their levels)
// exists from the start at 0, so a healthy robot's panels show 0, not "No data".
//
// Per last completed scan (gauges, set by PublishScan from the Diagnosis that
// `combwatch diagnose` computes; never recomputed here):
//   combwatch_scan_registration_success_ratio{kind}  kind="intra": summary.success_ratio,
//       "intra_visible": success_ratio_visible (the health figure), "intra_criterion": criterion_ratio
//   combwatch_scan_odometry_correction_pixels{axis="x|y|norm",stat="median|mean|p95"}
//   combwatch_scan_odometry_correction_meters{axis,stat}   the same x pixel_size_um * 1e-6
//   combwatch_scan_drift_pixels_per_step{axis="x|y",direction="forward|reverse"}
//   combwatch_scan_affine_deviation{stat="median"}
//   combwatch_scan_rotation_radians, combwatch_scan_scale_deviation, combwatch_scan_shear  (medians)
//   combwatch_scan_pairs{kind}  kind="intra": adjacent pairs, "intra_visible": visible ones
//   combwatch_scan_frames, combwatch_scan_duration_seconds, combwatch_scan_completed_timestamp_seconds
//   combwatch_scan_info{scan_id} (always 1, one series: the last scan's id, which
//       names its report /scans/<scan_id>/; an info metric, so the id label
//       churns one series per scan instead of every per-scan gauge)
// Counters: combwatch_frames_total, combwatch_frames_dropped_total{reason},
//   combwatch_can_frames_total, combwatch_can_errors_total{class},
//   combwatch_camera_reconnects_total, combwatch_camera_stalls_total, combwatch_scans_total{outcome},
//   combwatch_pairs_skipped_total, combwatch_mapping_jobs_total{outcome}.
// Others: combwatch_pair_registration_seconds (histogram),
//   combwatch_component_status{component} (0 OK, 1 WARN, 2 ERROR, 3 STALE),
//   combwatch_health_rule_status{component,rule} (the same values, per rule: what
//       the alert rules key on), combwatch_health_rule_value{component,rule} (the
//       figure the rule judged; NaN when it has none), combwatch_health_threshold
//       {component,rule,level="warn|error"} (the configured levels; PublishThresholds),
//   combwatch_driver_up{driver}, combwatch_scan_in_progress,
//   combwatch_mapping_queue_depth, combwatch_build_info{version} (always 1).
//
// Thread safety: every method may be called from any thread (prometheus-cpp
// metrics are atomic; the label caches are under a mutex). The exporter owns
// its server thread(s); destroying it stops them.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "combwatch/version.h"
#include "core/result.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/health/health.h"
#include "diagnostics/outcomes.h"

namespace combwatch {

inline constexpr size_t kMaxLabelValues = 16;
// combwatch_frames_dropped_total{reason}: every reason the daemon counts.
inline constexpr const char* kFrameDropReasons[] = {"incomplete",       "wrong_format", "unreadable",
                                                    "recorder_backlog", "no_scan",      "device_gap"};

// Pages served on the same endpoint beside /metrics (the daemon's per-scan
// reports under /scans/, docs/report.md). A request whose path is `prefix` or
// begins with `prefix` + "/" goes to the handler, GET and HEAD only (other
// methods: 405 with Allow: GET, HEAD); the exporter writes what it returns
// (HEAD without the body). The handler gets the target (path and query) with
// the path percent-encoded so that decoding it once gives the bytes the
// client meant ("/scans/%2e%2e" arrives as "/scans/.."), and runs on a server
// thread, several at once: it must be thread-safe and must not block for long.
struct HttpPage {
  int status = 200;                                  // 200, a redirect (301, 302) or an error
  std::string content_type = "text/plain; charset=utf-8";
  std::string body;                                  // used when `file` is empty
  std::filesystem::path file;                        // else streamed from this file
  std::string location;                              // for a redirect
};
using PageHandler = std::function<HttpPage(const std::string& target)>;
struct PageRoute {
  std::string prefix;  // "/scans": no trailing slash
  PageHandler handler;
};

struct MetricsOptions {
  std::string bind = "127.0.0.1:9464";  // HOST:PORT; port 0 = ephemeral
  std::string build_version = kVersion;  // combwatch_build_info{version}
  std::string robot = "unknown";        // the labels of every series
  std::string side = "unknown";
  int server_threads = 2;
  // combwatch_pair_registration_seconds bucket upper bounds, increasing.
  std::vector<double> registration_buckets = {0.005, 0.01, 0.02, 0.05, 0.1, 0.2, 0.5, 1, 2, 5};
  std::vector<PageRoute> pages;  // served beside /metrics; prefixes distinct, never "/metrics"

  bool IsValid(std::string* error) const;
};

class MetricsExporter {
 public:
  // Binds the endpoint. Error: invalid options or the address cannot be bound.
  static Result<std::unique_ptr<MetricsExporter>> Create(const MetricsOptions& options);
  // Shorthand for the daemon: bind "127.0.0.1:PORT" and the build version.
  static Result<std::unique_ptr<MetricsExporter>> Create(const std::string& bind, const std::string& build_version);
  ~MetricsExporter();
  MetricsExporter(const MetricsExporter&) = delete;
  MetricsExporter& operator=(const MetricsExporter&) = delete;

  int port() const;                       // the bound port (the ephemeral one for port 0)
  std::string address() const;            // "HOST:PORT" as bound
  const MetricsOptions& options() const;

  // The per-last-scan gauges from a Diagnosis,
  // scan_duration_seconds = end - start of the recording, completed_ns = its
  // end (Unix epoch ns). Also counts scans_total{outcome} once.
  void PublishScan(const Diagnosis& diagnosis, double scan_duration_seconds, int64_t completed_ns,
                   ScanOutcome outcome = ScanOutcome::kComplete);
  // The last scan's gauges restored at start (from the history): the same
  // gauges as PublishScan, without counting a scan.
  void RestoreScan(const std::string& scan_id, const ScanSummary& summary, double scan_duration_seconds,
                   int64_t completed_ns);
  // A scan that produced no diagnosis (interrupted before any pair, failed):
  // counts scans_total{outcome} and leaves the last scan's gauges alone.
  void CountScan(ScanOutcome outcome);

  void AddFrames(int64_t n);
  void AddFramesDropped(const std::string& reason, int64_t n);  // "incomplete", "wrong_format", "device_gap", ...
  void AddCanFrames(int64_t n);
  void AddCanErrors(const std::string& error_class, int64_t n);  // CanStats::errors_by_class keys
  void AddClockSteps(const std::string& stream, int64_t n);     // "frames", "positions", "can_log"
  void AddCameraReconnects(int64_t n);
  void AddCameraStalls(int64_t n);  // FrameStallWatch (daemon/lifecycle/frame_stall.h)
  void AddPairsSkipped(int64_t n);
  void CountMappingJob(MappingOutcome outcome);
  void ObservePairRegistration(double seconds);
  void SetComponentStatus(Component component, ComponentStatus status);
  void PublishHealth(const HealthReport& report);  // every component and rule at once
  void PublishThresholds(const HealthThresholds& thresholds);  // at start and after a reload
  void SetDriverUp(const std::string& driver, bool up);  // "camera", "positions", "gpio", ...
  void SetScanInProgress(bool in_progress);
  void SetMappingQueueDepth(int64_t depth);

  // The exposition text as a scrape would return it (tests, --dump).
  std::string Exposition() const;

  // Every metric family name the exporter defines (the dashboard and rule
  // tests check their expressions against it). Histograms add _bucket, _sum
  // and _count to their name when queried.
  static std::vector<std::string> MetricNames();

 private:
  struct Impl;
  explicit MetricsExporter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace combwatch
