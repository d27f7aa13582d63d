#include "diagnostics/metrics/metrics.h"

#include <CivetServer.h>
#include <civetweb.h>
#include <prometheus/counter.h>
#include <prometheus/exposer.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <algorithm>
#include <cmath>
#include <exception>
#include <map>
#include <mutex>
#include <cstring>
#include <set>

#include "core/host_port.h"
#include "core/scan/can.h"

namespace combwatch {
namespace {

using prometheus::Counter;
using prometheus::Family;
using prometheus::Gauge;
using prometheus::Histogram;
using prometheus::Labels;

// Label values from outside the exporter: [a-z0-9_], never empty.
std::string Sanitize(const std::string& value) {
  std::string out;
  for (char c : value) {
    if (c >= 'A' && c <= 'Z') c = char(c - 'A' + 'a');
    out += ((c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '_') ? c : '_';
  }
  return out.empty() ? "unknown" : out;
}

// civetweb matches handler URIs by prefix (/metrics would also answer
// /metricsx and /metrics/anything) and answers methods a handler lacks with
// 404 or 405 depending on the method. This runs before any handler: exactly
// GET /metrics (any query string) goes on; every other path gets 404, every
// other method on /metrics 405 with Allow: GET. Nothing here touches state.
int StrictRequest(mg_connection* conn) {
  const mg_request_info* ri = mg_get_request_info(conn);
  const char* uri = ri && ri->local_uri ? ri->local_uri : "";
  const char* method = ri && ri->request_method ? ri->request_method : "";
  auto reply = [&](int status, const char* reason, const char* extra, const char* body) {
    mg_printf(conn,
              "HTTP/1.1 %d %s\r\n%sContent-Type: text/plain; charset=utf-8\r\nContent-Length: %zu\r\n"
              "Connection: close\r\n\r\n%s",
              status, reason, extra, std::strlen(body), body);
    return status;
  };
  if (std::strcmp(uri, "/metrics") != 0) return reply(404, "Not Found", "", "only GET /metrics is served\n");
  if (std::strcmp(method, "GET") != 0) {
    return reply(405, "Method Not Allowed", "Allow: GET\r\n", "only GET /metrics is served\n");
  }
  return 0;
}

}  // namespace

bool MetricsOptions::IsValid(std::string* error) const {
  if (auto address = ParseHostPort(bind); !address.ok()) {
    *error = "bind " + address.error().message;
    return false;
  }
  if (build_version.empty()) { *error = "build_version must not be empty"; return false; }
  if (robot.empty() || side.empty()) { *error = "robot and side (the fallback labels) must not be empty"; return false; }
  if (server_threads < 1 || server_threads > 64) { *error = "server_threads must be in 1..64"; return false; }
  if (registration_buckets.empty()) { *error = "registration_buckets must not be empty"; return false; }
  for (size_t i = 0; i < registration_buckets.size(); ++i) {
    if (!std::isfinite(registration_buckets[i]) || registration_buckets[i] <= 0 ||
        (i > 0 && registration_buckets[i] <= registration_buckets[i - 1])) {
      *error = "registration_buckets must be positive, finite and increasing";
      return false;
    }
  }
  return true;
}

struct MetricsExporter::Impl {
  MetricsOptions options;
  std::shared_ptr<prometheus::Registry> registry = std::make_shared<prometheus::Registry>();
  CivetCallbacks callbacks;  // outlives the exposer (declared first)
  std::unique_ptr<prometheus::Exposer> exposer;
  int port = 0;

  // Per last scan.
  Family<Gauge>* success_ratio = nullptr;
  Family<Gauge>* correction_px = nullptr;
  Family<Gauge>* correction_m = nullptr;
  Family<Gauge>* drift = nullptr;
  Family<Gauge>* affine = nullptr;
  Family<Gauge>* rotation = nullptr;
  Family<Gauge>* scale = nullptr;
  Family<Gauge>* shear = nullptr;
  Family<Gauge>* pairs = nullptr;
  Family<Gauge>* frames = nullptr;
  Family<Gauge>* duration = nullptr;
  Family<Gauge>* completed = nullptr;
  // Counters.
  Family<Counter>* frames_total = nullptr;
  Family<Counter>* frames_dropped = nullptr;
  Family<Counter>* can_frames = nullptr;
  Family<Counter>* can_errors = nullptr;
  Family<Counter>* clock_steps = nullptr;
  Family<Counter>* reconnects = nullptr;
  Family<Counter>* stalls = nullptr;
  Family<Counter>* scans = nullptr;
  Family<Counter>* pairs_skipped = nullptr;
  Family<Counter>* mapping_jobs = nullptr;
  // Others.
  Family<Histogram>* registration_seconds = nullptr;
  Family<Gauge>* component_status = nullptr;
  Family<Gauge>* rule_status = nullptr;
  Family<Gauge>* rule_value = nullptr;
  Family<Gauge>* threshold = nullptr;
  Family<Gauge>* driver_up = nullptr;
  Family<Gauge>* in_progress = nullptr;
  Family<Gauge>* queue_depth = nullptr;
  Family<Gauge>* build_info = nullptr;

  std::mutex mutex;  // the bounded label sets below
  std::map<const void*, std::set<std::string>> seen_values;

  Labels Device(Labels extra = {}) const {
    extra["robot"] = options.robot;
    extra["side"] = options.side;
    return extra;
  }
  Labels Rule(HealthRule rule, Labels extra = {}) const {
    extra["component"] = ComponentName(RuleComponent(rule));
    extra["rule"] = HealthRuleName(rule);
    return Device(std::move(extra));
  }
  // The per-last-scan gauges (PublishScan, RestoreScan).
  void SetScanGauges(const ScanSummary& s, double scan_duration_seconds, int64_t completed_ns);
  // A sanitised value, or "other" once the family has kMaxLabelValues of them.
  std::string Bounded(const void* family, const std::string& raw) {
    const std::string value = Sanitize(raw);
    std::lock_guard<std::mutex> lock(mutex);
    auto& seen = seen_values[family];
    if (seen.count(value)) return value;
    if (seen.size() + 1 >= kMaxLabelValues) {
      seen.insert("other");
      return "other";
    }
    seen.insert(value);
    return value;
  }
};

namespace {

template <typename Builder>
auto& Make(Builder builder, prometheus::Registry& registry, const std::string& name, const std::string& help) {
  return builder.Name(name).Help(help).Register(registry);
}

}  // namespace

Result<std::unique_ptr<MetricsExporter>> MetricsExporter::Create(const std::string& bind,
                                                                 const std::string& build_version) {
  MetricsOptions options;
  options.bind = bind;
  options.build_version = build_version;
  return Create(options);
}

Result<std::unique_ptr<MetricsExporter>> MetricsExporter::Create(const MetricsOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"metrics options: " + why};
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  prometheus::Registry& r = *impl->registry;
  using prometheus::BuildCounter;
  using prometheus::BuildGauge;
  using prometheus::BuildHistogram;

  impl->success_ratio = &Make(BuildGauge(), r, "combwatch_scan_registration_success_ratio",
                              "Last completed scan: share of adjacent intra-row pairs registered successfully, by kind");
  impl->correction_px = &Make(BuildGauge(), r, "combwatch_scan_odometry_correction_pixels",
                              "Last completed scan: |odometry correction| of successful adjacent pairs, pixels");
  impl->correction_m = &Make(BuildGauge(), r, "combwatch_scan_odometry_correction_meters",
                             "Last completed scan: |odometry correction| of successful adjacent pairs, meters");
  impl->drift = &Make(BuildGauge(), r, "combwatch_scan_drift_pixels_per_step",
                      "Last completed scan: signed mean odometry correction per gantry step, pixels");
  impl->affine = &Make(BuildGauge(), r, "combwatch_scan_affine_deviation",
                       "Last completed scan: affine deviation of successful adjacent pairs");
  impl->rotation = &Make(BuildGauge(), r, "combwatch_scan_rotation_radians",
                         "Last completed scan: median rotation of successful adjacent pairs, radians");
  impl->scale = &Make(BuildGauge(), r, "combwatch_scan_scale_deviation",
                      "Last completed scan: median scale deviation of successful adjacent pairs");
  impl->shear = &Make(BuildGauge(), r, "combwatch_scan_shear",
                      "Last completed scan: median shear of successful adjacent pairs");
  impl->pairs = &Make(BuildGauge(), r, "combwatch_scan_pairs", "Last completed scan: adjacent intra-row pairs, by kind");
  impl->frames = &Make(BuildGauge(), r, "combwatch_scan_frames", "Last completed scan: frames");
  impl->duration = &Make(BuildGauge(), r, "combwatch_scan_duration_seconds", "Last completed scan: recording time");
  impl->completed = &Make(BuildGauge(), r, "combwatch_scan_completed_timestamp_seconds",
                          "Last completed scan: end of recording, Unix time");

  impl->frames_total = &Make(BuildCounter(), r, "combwatch_frames_total", "Camera frames received");
  impl->frames_dropped = &Make(BuildCounter(), r, "combwatch_frames_dropped_total",
                               "Camera frames dropped before recording, by reason");
  impl->can_frames = &Make(BuildCounter(), r, "combwatch_can_frames_total", "CAN frames read");
  impl->can_errors = &Make(BuildCounter(), r, "combwatch_can_errors_total", "CAN error frames, by class");
  impl->clock_steps = &Make(BuildCounter(), r, "combwatch_clock_steps_total",
                            "Steps of the host clock removed from recorded timestamps, by stream");
  impl->reconnects = &Make(BuildCounter(), r, "combwatch_camera_reconnects_total", "Camera reconnects");
  impl->stalls = &Make(BuildCounter(), r, "combwatch_camera_stalls_total",
                       "Camera silent for camera.frame_timeout_ms while the gantry moved along its row");
  impl->scans = &Make(BuildCounter(), r, "combwatch_scans_total", "Scans ended, by outcome");
  impl->pairs_skipped = &Make(BuildCounter(), r, "combwatch_pairs_skipped_total",
                              "Intra-row pairs not registered because diagnostics fell behind");
  impl->mapping_jobs = &Make(BuildCounter(), r, "combwatch_mapping_jobs_total", "Mapping jobs finished, by outcome");

  impl->registration_seconds = &Make(BuildHistogram(), r, "combwatch_pair_registration_seconds",
                                     "Time to register one pair");
  impl->component_status = &Make(BuildGauge(), r, "combwatch_component_status",
                                 "Health per component: 0 OK, 1 WARN, 2 ERROR, 3 STALE");
  impl->rule_status = &Make(BuildGauge(), r, "combwatch_health_rule_status",
                            "Health per rule (what the alert rules key on): 0 OK, 1 WARN, 2 ERROR, 3 STALE");
  impl->rule_value = &Make(BuildGauge(), r, "combwatch_health_rule_value",
                           "The figure each health rule judged (NaN: none), in the unit of its threshold");
  impl->threshold = &Make(BuildGauge(), r, "combwatch_health_threshold",
                          "The configured level of each health rule ([health] in combwatchd.toml)");
  impl->driver_up = &Make(BuildGauge(), r, "combwatch_driver_up", "1 when the driver is open and delivering");
  impl->in_progress = &Make(BuildGauge(), r, "combwatch_scan_in_progress", "1 while a scan is being recorded");
  impl->queue_depth = &Make(BuildGauge(), r, "combwatch_mapping_queue_depth", "Mapping jobs pending or running");
  impl->build_info = &Make(BuildGauge(), r, "combwatch_build_info", "Always 1; the build version as a label");

  // Series that exist from the start, so rate() and absent() work before the first event.
  impl->build_info->Add(impl->Device({{"version", options.build_version}})).Set(1);
  impl->in_progress->Add(impl->Device()).Set(0);
  impl->queue_depth->Add(impl->Device()).Set(0);
  impl->frames_total->Add(impl->Device());
  impl->can_frames->Add(impl->Device());
  impl->reconnects->Add(impl->Device());
  impl->stalls->Add(impl->Device());
  impl->pairs_skipped->Add(impl->Device());
  for (const char* stream : {"frames", "positions", "can_log"}) impl->clock_steps->Add(impl->Device({{"stream", stream}}));
  for (ScanOutcome o : AllOf<ScanOutcome>()) {
    impl->scans->Add(impl->Device({{"outcome", ScanOutcomeName(o)}}));
  }
  for (MappingOutcome o : AllOf<MappingOutcome>()) {
    impl->mapping_jobs->Add(impl->Device({{"outcome", MappingOutcomeName(o)}}));
  }
  for (const char* reason : kFrameDropReasons) {
    impl->Bounded(impl->frames_dropped, reason);
    impl->frames_dropped->Add(impl->Device({{"reason", reason}}));
  }
  for (const std::string& cls : CanErrorClassLabels()) {
    impl->Bounded(impl->can_errors, cls);
    impl->can_errors->Add(impl->Device({{"class", cls}}));
  }
  // Health: STALE until the first evaluation, the default levels until PublishThresholds.
  for (Component c : kAllComponents) {
    impl->component_status->Add(impl->Device({{"component", ComponentName(c)}})).Set(double(int(ComponentStatus::kStale)));
  }
  for (HealthRule rule : kAllHealthRules) {
    impl->rule_status->Add(impl->Rule(rule)).Set(double(int(ComponentStatus::kStale)));
    impl->rule_value->Add(impl->Rule(rule)).Set(std::nan(""));
  }
  impl->registration_seconds->Add(impl->Device(), Histogram::BucketBoundaries(options.registration_buckets));

  try {
    impl->callbacks.begin_request = StrictRequest;
    impl->exposer = std::make_unique<prometheus::Exposer>(
        std::vector<std::string>{"listening_ports", options.bind, "num_threads", std::to_string(options.server_threads),
                                 "request_timeout_ms", "10000"},
        &impl->callbacks);
    impl->exposer->RegisterCollectable(impl->registry, "/metrics");
    const std::vector<int> ports = impl->exposer->GetListeningPorts();
    if (ports.empty()) return Error{"metrics: bound " + options.bind + " but no listening port reported"};
    impl->port = ports.front();
  } catch (const std::exception& e) {
    return Error{"metrics: cannot listen on " + options.bind + ": " + e.what()};
  }
  auto exporter = std::unique_ptr<MetricsExporter>(new MetricsExporter(std::move(impl)));
  exporter->PublishThresholds(HealthThresholds{});
  return exporter;
}

MetricsExporter::MetricsExporter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
MetricsExporter::~MetricsExporter() = default;

int MetricsExporter::port() const { return impl_->port; }

std::string MetricsExporter::address() const {
  auto address = ParseHostPort(impl_->options.bind);  // valid: Create checked it
  address->port = impl_->port;
  return address->ToString();
}

const MetricsOptions& MetricsExporter::options() const { return impl_->options; }

void MetricsExporter::Impl::SetScanGauges(const ScanSummary& s, double scan_duration_seconds, int64_t completed_ns) {
  auto L = [&](Labels extra = {}) { return Device(std::move(extra)); };
  success_ratio->Add(L({{"kind", "intra"}})).Set(s.success_ratio);
  success_ratio->Add(L({{"kind", "intra_visible"}})).Set(s.success_ratio_visible);
  success_ratio->Add(L({{"kind", "intra_criterion"}})).Set(s.criterion_ratio);

  const double meters_per_px = s.pixel_size_um * 1e-6;
  struct Axis { const char* name; const Stats* stats; };
  for (const Axis& a : {Axis{"x", &s.correction_x}, Axis{"y", &s.correction_y}, Axis{"norm", &s.correction_norm}}) {
    struct Stat { const char* name; double value; };
    for (const Stat& st : {Stat{"median", a.stats->median}, Stat{"mean", a.stats->mean}, Stat{"p95", a.stats->p95}}) {
      correction_px->Add(L({{"axis", a.name}, {"stat", st.name}})).Set(st.value);
      correction_m->Add(L({{"axis", a.name}, {"stat", st.name}})).Set(st.value * meters_per_px);
    }
  }
  struct Dir { const char* name; const DirectionSummary* d; };
  for (const Dir& dir : {Dir{"forward", &s.forward}, Dir{"reverse", &s.reverse}}) {
    drift->Add(L({{"axis", "x"}, {"direction", dir.name}})).Set(dir.d->drift_px_per_step[0]);
    drift->Add(L({{"axis", "y"}, {"direction", dir.name}})).Set(dir.d->drift_px_per_step[1]);
  }
  affine->Add(L({{"stat", "median"}})).Set(s.affine_deviation.median);
  rotation->Add(L()).Set(s.rotation_rad.median);
  scale->Add(L()).Set(s.scale_deviation.median);
  shear->Add(L()).Set(s.shear.median);
  pairs->Add(L({{"kind", "intra"}})).Set(double(s.pairs));
  pairs->Add(L({{"kind", "intra_visible"}})).Set(double(s.visible_pairs));
  frames->Add(L()).Set(double(s.frames));
  duration->Add(L()).Set(scan_duration_seconds);
  completed->Add(L()).Set(double(completed_ns) * 1e-9);
}

void MetricsExporter::PublishScan(const Diagnosis& d, double scan_duration_seconds, int64_t completed_ns,
                                  ScanOutcome outcome) {
  impl_->SetScanGauges(d.summary, scan_duration_seconds, completed_ns);
  CountScan(outcome);
}

void MetricsExporter::RestoreScan(const ScanSummary& summary, double scan_duration_seconds, int64_t completed_ns) {
  impl_->SetScanGauges(summary, scan_duration_seconds, completed_ns);
}

void MetricsExporter::CountScan(ScanOutcome outcome) {
  impl_->scans->Add(impl_->Device({{"outcome", ScanOutcomeName(outcome)}})).Increment();
}

void MetricsExporter::AddFrames(int64_t n) {
  if (n > 0) impl_->frames_total->Add(impl_->Device()).Increment(double(n));
}

void MetricsExporter::AddFramesDropped(const std::string& reason, int64_t n) {
  if (n <= 0) return;
  const std::string value = impl_->Bounded(impl_->frames_dropped, reason);
  impl_->frames_dropped->Add(impl_->Device({{"reason", value}})).Increment(double(n));
}

void MetricsExporter::AddCanFrames(int64_t n) {
  if (n > 0) impl_->can_frames->Add(impl_->Device()).Increment(double(n));
}

void MetricsExporter::AddCanErrors(const std::string& error_class, int64_t n) {
  if (n <= 0) return;
  const std::string value = impl_->Bounded(impl_->can_errors, error_class);
  impl_->can_errors->Add(impl_->Device({{"class", value}})).Increment(double(n));
}

void MetricsExporter::AddClockSteps(const std::string& stream, int64_t n) {
  if (n <= 0) return;
  const std::string value = impl_->Bounded(impl_->clock_steps, stream);
  impl_->clock_steps->Add(impl_->Device({{"stream", value}})).Increment(double(n));
}

void MetricsExporter::AddCameraReconnects(int64_t n) {
  if (n > 0) impl_->reconnects->Add(impl_->Device()).Increment(double(n));
}

void MetricsExporter::AddCameraStalls(int64_t n) {
  if (n > 0) impl_->stalls->Add(impl_->Device()).Increment(double(n));
}

void MetricsExporter::AddPairsSkipped(int64_t n) {
  if (n > 0) impl_->pairs_skipped->Add(impl_->Device()).Increment(double(n));
}

void MetricsExporter::CountMappingJob(MappingOutcome outcome) {
  impl_->mapping_jobs->Add(impl_->Device({{"outcome", MappingOutcomeName(outcome)}})).Increment();
}

void MetricsExporter::ObservePairRegistration(double seconds) {
  if (!std::isfinite(seconds) || seconds < 0) return;
  impl_->registration_seconds->Add(impl_->Device(), Histogram::BucketBoundaries(impl_->options.registration_buckets))
      .Observe(seconds);
}

void MetricsExporter::SetComponentStatus(Component component, ComponentStatus status) {
  impl_->component_status->Add(impl_->Device({{"component", ComponentName(component)}}))
      .Set(double(static_cast<int>(status)));
}

void MetricsExporter::PublishHealth(const HealthReport& report) {
  for (const ComponentHealth& c : report.components) SetComponentStatus(c.component, c.status);
  for (const RuleVerdict& v : report.rules) {
    impl_->rule_status->Add(impl_->Rule(v.rule)).Set(double(static_cast<int>(v.status)));
    impl_->rule_value->Add(impl_->Rule(v.rule)).Set(v.value);
  }
}

void MetricsExporter::PublishThresholds(const HealthThresholds& thresholds) {
  for (const RuleLevel& l : RuleLevels(thresholds)) {
    const char* level = l.level == ComponentStatus::kError ? "error" : "warn";
    impl_->threshold->Add(impl_->Rule(l.rule, {{"level", level}})).Set(l.value);
  }
}

void MetricsExporter::SetDriverUp(const std::string& driver, bool up) {
  const std::string value = impl_->Bounded(impl_->driver_up, driver);
  impl_->driver_up->Add(impl_->Device({{"driver", value}})).Set(up ? 1 : 0);
}

void MetricsExporter::SetScanInProgress(bool in_progress) {
  impl_->in_progress->Add(impl_->Device()).Set(in_progress ? 1 : 0);
}

void MetricsExporter::SetMappingQueueDepth(int64_t depth) {
  impl_->queue_depth->Add(impl_->Device()).Set(double(std::max<int64_t>(0, depth)));
}

std::string MetricsExporter::Exposition() const {
  return prometheus::TextSerializer().Serialize(impl_->registry->Collect());
}

std::vector<std::string> MetricsExporter::MetricNames() {
  return {"combwatch_scan_registration_success_ratio",
          "combwatch_scan_odometry_correction_pixels",
          "combwatch_scan_odometry_correction_meters",
          "combwatch_scan_drift_pixels_per_step",
          "combwatch_scan_affine_deviation",
          "combwatch_scan_rotation_radians",
          "combwatch_scan_scale_deviation",
          "combwatch_scan_shear",
          "combwatch_scan_pairs",
          "combwatch_scan_frames",
          "combwatch_scan_duration_seconds",
          "combwatch_scan_completed_timestamp_seconds",
          "combwatch_frames_total",
          "combwatch_frames_dropped_total",
          "combwatch_can_frames_total",
          "combwatch_can_errors_total",
          "combwatch_clock_steps_total",
          "combwatch_camera_reconnects_total",
          "combwatch_camera_stalls_total",
          "combwatch_scans_total",
          "combwatch_pairs_skipped_total",
          "combwatch_mapping_jobs_total",
          "combwatch_pair_registration_seconds",
          "combwatch_component_status",
          "combwatch_health_rule_status",
          "combwatch_health_rule_value",
          "combwatch_health_threshold",
          "combwatch_driver_up",
          "combwatch_scan_in_progress",
          "combwatch_mapping_queue_depth",
          "combwatch_build_info"};
}

}  // namespace combwatch
