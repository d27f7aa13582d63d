#include "diagnostics/metrics/metrics.h"

#include <CivetServer.h>
#include <civetweb.h>
#include <prometheus/counter.h>
#include <prometheus/family.h>
#include <prometheus/gauge.h>
#include <prometheus/histogram.h>
#include <prometheus/registry.h>
#include <prometheus/text_serializer.h>

#include <sys/stat.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <exception>
#include <map>
#include <mutex>
#include <cstring>
#include <set>

#include "core/host_port.h"
#include "core/io/http_status.h"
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

// The status line and headers of every answer: one request per connection.
void WriteHead(mg_connection* conn, int status, const std::string& extra_headers, const std::string& content_type,
               long long content_length) {
  mg_printf(conn,
            "HTTP/1.1 %d %s\r\n%sContent-Type: %s\r\nContent-Length: %lld\r\nCache-Control: no-cache\r\n"
            "X-Content-Type-Options: nosniff\r\nConnection: close\r\n\r\n",
            status, HttpReasonPhrase(status), extra_headers.c_str(), content_type.c_str(), content_length);
}

int Reply(mg_connection* conn, int status, const std::string& extra_headers,
          const std::string& content_type, const std::string& body, bool send_body) {
  WriteHead(conn, status, extra_headers, content_type, static_cast<long long>(body.size()));
  if (send_body && !body.empty()) mg_write(conn, body.data(), body.size());
  return status;
}

// The target for a PageRoute handler. civetweb has percent-decoded the path
// once in place (request_uri) and split off the query; '%', '?' and '#' that
// the decoding produced are escaped again, so the handler can decode the path
// exactly once more and get the bytes the client meant.
std::string PageTarget(const mg_request_info* ri) {
  std::string target;
  for (const char* p = ri->request_uri ? ri->request_uri : ""; *p; ++p) {
    switch (*p) {
      case '%': target += "%25"; break;
      case '?': target += "%3F"; break;
      case '#': target += "%23"; break;
      default: target += *p;
    }
  }
  if (ri->query_string) target += std::string("?") + ri->query_string;
  return target;
}

// A page from a PageRoute handler: its body, or its file streamed in chunks.
int SendPage(mg_connection* conn, const HttpPage& page, bool send_body) {
  std::string extra;
  if (page.status >= 300 && page.status < 400) extra = "Location: " + page.location + "\r\n";
  if (page.file.empty() || page.status != 200)
    return Reply(conn, page.status, extra, page.content_type, page.body, send_body);
  std::FILE* f = std::fopen(page.file.c_str(), "rb");
  if (!f) return Reply(conn, 404, "", "text/plain; charset=utf-8", "cannot open\n", send_body);
  std::unique_ptr<std::FILE, int (*)(std::FILE*)> closer(f, std::fclose);
  struct stat st {};
  if (::fstat(::fileno(f), &st) != 0 || !S_ISREG(st.st_mode))
    return Reply(conn, 404, "", "text/plain; charset=utf-8", "not a file\n", send_body);
  WriteHead(conn, 200, "", page.content_type, static_cast<long long>(st.st_size));
  if (send_body) {
    // Exactly the announced length, even if the file grows meanwhile.
    std::vector<char> chunk(64 * 1024);
    long long left = static_cast<long long>(st.st_size);
    while (left > 0) {
      const size_t n = std::fread(chunk.data(), 1, size_t(std::min<long long>(left, (long long)chunk.size())), f);
      if (n == 0) break;  // shrunk or unreadable: the client sees a short body
      if (mg_write(conn, chunk.data(), n) <= 0) break;  // the client went away
      left -= static_cast<long long>(n);
    }
  }
  return 200;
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
  for (size_t i = 0; i < pages.size(); ++i) {
    const std::string& p = pages[i].prefix;
    if (p.size() < 2 || p.front() != '/' || p.back() == '/' || p == "/metrics" || p.rfind("/metrics/", 0) == 0) {
      *error = "page prefix \"" + p + "\" must be /NAME, not end in '/' and not be /metrics";
      return false;
    }
    if (!pages[i].handler) { *error = "page prefix " + p + " has no handler"; return false; }
    for (size_t j = 0; j < i; ++j)
      if (pages[j].prefix == p) { *error = "page prefix " + p + " given twice"; return false; }
  }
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
  CivetCallbacks callbacks;  // outlives the server (declared first)
  std::unique_ptr<CivetServer> server;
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
  Family<Gauge>* scan_info = nullptr;
  Gauge* scan_info_series = nullptr;  // the last scan's, under `mutex`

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
  // Every request, before civetweb's own routing (Create installs it).
  int Route(mg_connection* conn);
  // The per-last-scan gauges (PublishScan, RestoreScan).
  void SetScanGauges(const ScanSummary& s, double scan_duration_seconds, int64_t completed_ns);
  // combwatch_scan_info{scan_id}: one series, the last scan's (the old one goes).
  void SetScanInfo(const std::string& scan_id);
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
  impl->scan_info = &Make(BuildGauge(), r, "combwatch_scan_info",
                          "Always 1; the last completed scan's id as a label (its report: /scans/<scan_id>/)");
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
    // Every request is answered by Impl::Route in begin_request; civetweb's
    // own routing (prefix matches, its method table) never runs.
    impl->callbacks.begin_request = [](mg_connection* conn) {
      const mg_request_info* ri = mg_get_request_info(conn);
      auto* server = ri ? static_cast<CivetServer*>(ri->user_data) : nullptr;
      auto* self = server ? static_cast<Impl*>(const_cast<void*>(server->getUserContext())) : nullptr;
      if (!self) return 0;
      try {
        return self->Route(conn);
      } catch (...) {  // nothing may unwind into civetweb's C frames
        mg_printf(conn, "HTTP/1.1 500 Internal Server Error\r\nContent-Length: 0\r\nConnection: close\r\n\r\n");
        return 500;
      }
    };
    impl->server = std::make_unique<CivetServer>(
        std::vector<std::string>{"listening_ports", options.bind, "num_threads", std::to_string(options.server_threads),
                                 "request_timeout_ms", "10000"},
        &impl->callbacks, impl.get());
    const std::vector<int> ports = impl->server->getListeningPorts();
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
  // No pair measured the affine part (none succeeded, or a bee carpet left
  // only translation pairs): NaN, a gap on the dashboard, not a perfect mount.
  affine->Add(L({{"stat", "median"}})).Set(s.affine_deviation.MedianOrNaN());
  rotation->Add(L()).Set(s.rotation_rad.MedianOrNaN());
  scale->Add(L()).Set(s.scale_deviation.MedianOrNaN());
  shear->Add(L()).Set(s.shear.MedianOrNaN());
  pairs->Add(L({{"kind", "intra"}})).Set(double(s.pairs));
  pairs->Add(L({{"kind", "intra_visible"}})).Set(double(s.visible_pairs));
  frames->Add(L()).Set(double(s.frames));
  duration->Add(L()).Set(scan_duration_seconds);
  completed->Add(L()).Set(double(completed_ns) * 1e-9);
}

void MetricsExporter::Impl::SetScanInfo(const std::string& scan_id) {
  // The id verbatim (the report's URL needs it), cut to a sane length on a
  // UTF-8 character boundary (an invalid label value fails the whole
  // scrape); one series at a time, so it adds no cardinality. The new
  // series exists before the old one goes: no scrape sees none.
  std::string id = scan_id.empty() ? "unknown" : scan_id;
  if (id.size() > 200) {
    size_t cut = 200;
    while (cut > 0 && (static_cast<unsigned char>(id[cut]) & 0xC0) == 0x80) --cut;
    id.resize(cut);
  }
  std::lock_guard<std::mutex> lock(mutex);
  Gauge* next = &scan_info->Add(Device({{"scan_id", id}}));
  next->Set(1);
  if (scan_info_series && scan_info_series != next) scan_info->Remove(scan_info_series);
  scan_info_series = next;
}

void MetricsExporter::PublishScan(const Diagnosis& d, double scan_duration_seconds, int64_t completed_ns,
                                  ScanOutcome outcome) {
  impl_->SetScanGauges(d.summary, scan_duration_seconds, completed_ns);
  impl_->SetScanInfo(d.scan_id);
  CountScan(outcome);
}

void MetricsExporter::RestoreScan(const std::string& scan_id, const ScanSummary& summary,
                                  double scan_duration_seconds, int64_t completed_ns) {
  impl_->SetScanGauges(summary, scan_duration_seconds, completed_ns);
  impl_->SetScanInfo(scan_id);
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

// Exactly GET /metrics (any query string) is the exposition; a PageRoute
// prefix goes to its handler (GET, HEAD); every other path is 404, every
// other method 405. Nothing here touches the metrics.
int MetricsExporter::Impl::Route(mg_connection* conn) {
  const mg_request_info* ri = mg_get_request_info(conn);
  const std::string path = ri->local_uri ? ri->local_uri : "";
  const std::string method = ri->request_method ? ri->request_method : "";
  const std::string text = "text/plain; charset=utf-8";
  const bool body_allowed = method != "HEAD";  // a reply to HEAD has no body, whatever its status
  for (const PageRoute& route : options.pages) {
    const std::string raw = ri->request_uri ? ri->request_uri : "";
    if (raw != route.prefix && raw.rfind(route.prefix + "/", 0) != 0) continue;
    if (method != "GET" && method != "HEAD")
      return Reply(conn, 405, "Allow: GET, HEAD\r\n", text, "only GET and HEAD\n", body_allowed);
    HttpPage page;
    try {
      page = route.handler(PageTarget(ri));
    } catch (...) {  // a body that says nothing about the tree
      return Reply(conn, 500, "", text, "internal error\n", method == "GET");
    }
    return SendPage(conn, page, method == "GET");
  }
  if (path != "/metrics" || (ri->request_uri && std::string(ri->request_uri) != "/metrics"))
    return Reply(conn, 404, "", text, "only GET /metrics is served here\n", body_allowed);
  if (method != "GET")
    return Reply(conn, 405, "Allow: GET\r\n", text, "only GET /metrics\n", body_allowed);
  std::string body;
  try {
    body = prometheus::TextSerializer().Serialize(registry->Collect());
  } catch (const std::exception& e) {
    return Reply(conn, 500, "", text, std::string(e.what()) + "\n", true);
  }
  return Reply(conn, 200, "", "text/plain; version=0.0.4; charset=utf-8", body, true);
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
          "combwatch_build_info",
          "combwatch_scan_info"};
}

}  // namespace combwatch
