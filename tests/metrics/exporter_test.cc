// MetricsExporter over loopback HTTP: what a scrape returns, that the gauges
// are the Diagnosis' numbers, that the exposition passes `promtool check
// metrics`, and that nothing but GET /metrics answers or changes state.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <fstream>
#include <iterator>
#include <filesystem>
#include <map>
#include <mutex>
#include <stdexcept>
#include <set>
#include <sstream>

#include "core/scan/can.h"
#include "diagnostics/metrics/metrics.h"
#include "tests/metrics/exposition.h"
#include "tests/support/http_client.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

namespace fs = std::filesystem;

using testing::HttpRequest;

std::unique_ptr<MetricsExporter> Exporter(MetricsOptions o = {}) {
  o.bind = "127.0.0.1:0";
  o.robot = "r1";
  o.side = "config_side";
  o.build_version = "9.8.7";
  auto e = MetricsExporter::Create(o);
  EXPECT_TRUE(e.ok()) << (e.ok() ? "" : e.error().message);
  return e.ok() ? std::move(*e) : nullptr;
}

std::string Scrape(const MetricsExporter& e) {
  auto r = HttpRequest("127.0.0.1", e.port(), "GET", "/metrics");
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  if (!r.ok()) return "";
  EXPECT_EQ(r->status, 200);
  return r->body;
}

// A Diagnosis whose every exported field has its own value.
Diagnosis Distinct() {
  Diagnosis d;
  d.scan_id = "scan-7";
  d.robot = "hive-robot";
  d.side = "A";
  ScanSummary& s = d.summary;
  s.frames = 123;
  s.pairs = 40;
  s.visible_pairs = 31;
  s.success_ratio = 0.875;
  s.success_ratio_visible = 0.9375;
  s.criterion_ratio = 0.95;
  s.correction_x = {0.11, 0.12, 0.01, 0.13, 40};
  s.correction_y = {0.21, 0.22, 0.02, 0.23, 40};
  s.correction_norm = {0.31, 0.32, 0.03, 0.33, 40};
  s.affine_deviation = {0.0041, 0.0042, 0.0001, 0.0043, 40};
  s.rotation_rad = {-0.0015, 0, 0, 0, 40};
  s.scale_deviation = {0.0025, 0, 0, 0, 40};
  s.shear = {0.0035, 0, 0, 0, 40};
  s.forward.drift_px_per_step = {0.5, -0.25};
  s.reverse.drift_px_per_step = {-0.75, 0.125};
  s.pixel_size_um = 40;
  return d;
}

TEST(MetricsExporter, EphemeralPortServesMetricsWithBuildInfo) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  EXPECT_GT(e->port(), 0);
  EXPECT_EQ(e->address(), "127.0.0.1:" + std::to_string(e->port()));
  auto r = HttpRequest("127.0.0.1", e->port(), "GET", "/metrics");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->status, 200);
  EXPECT_NE(r->headers["content-type"].find("text/plain"), std::string::npos);
  const Exposition x = Exposition::Parse(r->body);
  EXPECT_EQ(x.Value("combwatch_build_info", {{"version", "9.8.7"}, {"robot", "r1"}, {"side", "config_side"}}), 1);
  EXPECT_EQ(x.Value("combwatch_scan_in_progress", {}), 0);
  EXPECT_EQ(x.Value("combwatch_scans_total", {{"outcome", "interrupted"}}), 0);
  // No per-scan gauge before a scan: a dashboard shows "no data", not zeros.
  EXPECT_EQ(x.Count("combwatch_scan_frames"), 0u);
}

TEST(MetricsExporter, PerScanGaugesEqualTheDiagnosis) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  const Diagnosis d = Distinct();
  e->PublishScan(d, 612.5, 1'765'000'000'123'000'000, ScanOutcome::kComplete);
  const Exposition x = Exposition::Parse(Scrape(*e));
  const Labels scan = {{"robot", "r1"}, {"side", "config_side"}};  // the daemon's, not the scan's hive-robot / A
  auto with = [&](Labels extra) {
    extra.insert(scan.begin(), scan.end());
    return extra;
  };
  const ScanSummary& s = d.summary;
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_registration_success_ratio", with({{"kind", "intra"}})), s.success_ratio);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_registration_success_ratio", with({{"kind", "intra_visible"}})),
                   s.success_ratio_visible);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_registration_success_ratio", with({{"kind", "intra_criterion"}})),
                   s.criterion_ratio);
  const std::map<std::string, const Stats*> axes = {
      {"x", &s.correction_x}, {"y", &s.correction_y}, {"norm", &s.correction_norm}};
  for (const auto& [axis, st] : axes) {
    const std::map<std::string, double> stats = {{"median", st->median}, {"mean", st->mean}, {"p95", st->p95}};
    for (const auto& [stat, v] : stats) {
      EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_odometry_correction_pixels", with({{"axis", axis}, {"stat", stat}})), v)
          << axis << " " << stat;
      EXPECT_NEAR(x.Value("combwatch_scan_odometry_correction_meters", with({{"axis", axis}, {"stat", stat}})),
                  v * 40e-6, 1e-15);
    }
  }
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_drift_pixels_per_step", with({{"axis", "x"}, {"direction", "forward"}})), 0.5);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_drift_pixels_per_step", with({{"axis", "y"}, {"direction", "forward"}})),
                   -0.25);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_drift_pixels_per_step", with({{"axis", "x"}, {"direction", "reverse"}})),
                   -0.75);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_drift_pixels_per_step", with({{"axis", "y"}, {"direction", "reverse"}})),
                   0.125);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_affine_deviation", with({{"stat", "median"}})), 0.0041);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_rotation_radians", scan), -0.0015);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_scale_deviation", scan), 0.0025);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_shear", scan), 0.0035);
  EXPECT_EQ(x.Value("combwatch_scan_pairs", with({{"kind", "intra"}})), 40);
  EXPECT_EQ(x.Value("combwatch_scan_pairs", with({{"kind", "intra_visible"}})), 31);
  EXPECT_EQ(x.Value("combwatch_scan_frames", scan), 123);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_duration_seconds", scan), 612.5);
  EXPECT_NEAR(x.Value("combwatch_scan_completed_timestamp_seconds", scan), 1765000000.123, 1e-3);
  EXPECT_EQ(x.Value("combwatch_scans_total", with({{"outcome", "complete"}})), 1);
}

// A scan whose successful pairs all measured the translation alone (a bee
// carpet): the affine gauges are NaN, not the 0 of a perfect mount; the
// correction is still there.
TEST(MetricsExporter, NoAffinePairLeavesTheAffineGaugesEmpty) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  Diagnosis d = Distinct();
  d.summary.affine_deviation = {};
  d.summary.rotation_rad = {};
  d.summary.scale_deviation = {};
  d.summary.shear = {};
  e->PublishScan(d, 612.5, 1'765'000'000'123'000'000, ScanOutcome::kComplete);
  const Exposition x = Exposition::Parse(Scrape(*e));
  const Labels scan = {{"robot", "r1"}, {"side", "config_side"}};
  Labels median = scan;
  median["stat"] = "median";
  for (const char* name : {"combwatch_scan_affine_deviation", "combwatch_scan_rotation_radians",
                           "combwatch_scan_scale_deviation", "combwatch_scan_shear"})
    EXPECT_EQ(x.Count(name), 1u) << name << ": the series is there, its value NaN";
  EXPECT_TRUE(std::isnan(x.Value("combwatch_scan_affine_deviation", median)));
  EXPECT_TRUE(std::isnan(x.Value("combwatch_scan_rotation_radians", scan)));
  EXPECT_TRUE(std::isnan(x.Value("combwatch_scan_scale_deviation", scan)));
  EXPECT_TRUE(std::isnan(x.Value("combwatch_scan_shear", scan)));
  Labels norm = scan;
  norm["axis"] = "norm";
  norm["stat"] = "median";
  EXPECT_DOUBLE_EQ(x.Value("combwatch_scan_odometry_correction_pixels", norm), 0.31);
}

TEST(MetricsExporter, EverySeriesCarriesTheDaemonsLabelsWhateverTheScanSays) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  Diagnosis d = Distinct();  // scan.json said robot hive-robot, side A
  e->PublishScan(d, 1, 0);
  d.robot.clear();
  d.side.clear();
  e->PublishScan(d, 1, 0);
  e->CountScan(ScanOutcome::kFailed);
  e->AddPairsSkipped(2);
  e->PublishHealth(EvaluateHealth(HealthInputs{}, HealthThresholds{}));
  const Exposition x = Exposition::Parse(Scrape(*e));
  EXPECT_EQ(x.Value("combwatch_scan_frames", {{"robot", "r1"}, {"side", "config_side"}}), 123);
  EXPECT_EQ(x.Count("combwatch_scan_frames"), 1u);  // one series, not one per label set a scan carried
  EXPECT_EQ(x.Value("combwatch_scans_total", {{"outcome", "complete"}}), 2);
  size_t checked = 0;
  for (const auto& sample : x.samples) {
    if (sample.name.rfind("combwatch_", 0) != 0) continue;
    EXPECT_EQ(sample.labels.at("robot"), "r1") << sample.line;
    EXPECT_EQ(sample.labels.at("side"), "config_side") << sample.line;
    ++checked;
  }
  EXPECT_GT(checked, 100u);
}

TEST(MetricsExporter, KnownLabelValuesExistFromTheStart) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  const Exposition x = Exposition::Parse(Scrape(*e));
  for (const char* reason : kFrameDropReasons) {
    EXPECT_EQ(x.Value("combwatch_frames_dropped_total", {{"reason", reason}}), 0) << reason;
  }
  EXPECT_EQ(x.Count("combwatch_frames_dropped_total"), std::size(kFrameDropReasons));
  for (const std::string& cls : CanErrorClassLabels()) {
    EXPECT_EQ(x.Value("combwatch_can_errors_total", {{"class", cls}}), 0) << cls;
  }
  EXPECT_EQ(x.Count("combwatch_can_errors_total"), CanErrorClassLabels().size());
  for (const char* outcome : {"complete", "interrupted", "failed"}) {
    EXPECT_EQ(x.Value("combwatch_scans_total", {{"outcome", outcome}}), 0) << outcome;
  }
  for (const char* stream : {"frames", "positions", "can_log"}) {
    EXPECT_EQ(x.Value("combwatch_clock_steps_total", {{"stream", stream}}), 0) << stream;
  }
  // Health: STALE until the daemon's first evaluation; every rule and its levels.
  for (Component c : kAllComponents) {
    EXPECT_EQ(x.Value("combwatch_component_status", {{"component", ComponentName(c)}}), 3) << ComponentName(c);
  }
  for (HealthRule r : kAllHealthRules) {
    const Labels l = {{"rule", HealthRuleName(r)}, {"component", ComponentName(RuleComponent(r))}};
    EXPECT_EQ(x.Value("combwatch_health_rule_status", l), 3) << HealthRuleName(r);
  }
  EXPECT_EQ(x.Count("combwatch_health_rule_value"), size_t(kHealthRuleCount));
  const std::vector<RuleLevel> levels = RuleLevels(HealthThresholds{});
  EXPECT_EQ(x.Count("combwatch_health_threshold"), levels.size());
  for (const RuleLevel& l : levels) {
    const char* level = l.level == ComponentStatus::kError ? "error" : "warn";
    EXPECT_DOUBLE_EQ(x.Value("combwatch_health_threshold", {{"rule", HealthRuleName(l.rule)}, {"level", level}}),
                     l.value)
        << l.field;
  }
  // A unknown CAN class still fits under the bound beside the known ones.
  e->AddCanErrors("vendor_specific", 1);
  EXPECT_EQ(Exposition::Parse(Scrape(*e)).Value("combwatch_can_errors_total", {{"class", "vendor_specific"}}), 1);
}

TEST(MetricsExporter, ThresholdsAreTheConfiguredOnes) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  HealthThresholds t;
  t.drift_px_per_step_warn = 0.25;
  t.drift_px_per_step_error = 0.75;
  t.seconds_without_scan_warn = 600;
  e->PublishThresholds(t);
  const Exposition x = Exposition::Parse(Scrape(*e));
  EXPECT_EQ(x.Value("combwatch_health_threshold", {{"rule", "odometry_drift"}, {"level", "warn"}}), 0.25);
  EXPECT_EQ(x.Value("combwatch_health_threshold", {{"rule", "odometry_drift"}, {"level", "error"}}), 0.75);
  EXPECT_EQ(x.Value("combwatch_health_threshold", {{"rule", "scan_age"}, {"level", "warn"}}), 600);
  EXPECT_EQ(x.Value("combwatch_health_threshold", {{"rule", "first_scan"}, {"level", "warn"}}), 600);
  EXPECT_EQ(x.Value("combwatch_health_threshold",
                    {{"rule", "odometry_drift"}, {"level", "error"}, {"component", "odometry"}}),
            0.75);
}

TEST(MetricsExporter, CountersGaugesAndHistogram) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  e->AddFrames(10);
  e->AddFrames(5);
  e->AddFramesDropped("incomplete", 2);
  e->AddFramesDropped("Wrong-Format", 1);  // sanitised to wrong_format
  e->AddCanFrames(100);
  e->AddCanErrors("bus_off", 3);
  e->AddCameraReconnects(1);
  e->CountScan(ScanOutcome::kInterrupted);
  e->AddPairsSkipped(4);
  e->CountMappingJob(MappingOutcome::kDone);
  e->CountMappingJob(MappingOutcome::kFailed);
  e->CountMappingJob(MappingOutcome::kFailed);
  e->ObservePairRegistration(0.015);
  e->ObservePairRegistration(0.3);
  e->ObservePairRegistration(-1);  // ignored
  e->SetComponentStatus(Component::kMount, ComponentStatus::kError);
  e->SetDriverUp("camera", true);
  e->SetDriverUp("positions", false);
  e->SetScanInProgress(true);
  e->SetMappingQueueDepth(3);
  const Exposition x = Exposition::Parse(Scrape(*e));
  EXPECT_EQ(x.Value("combwatch_frames_total", {}), 15);
  EXPECT_EQ(x.Value("combwatch_frames_dropped_total", {{"reason", "incomplete"}}), 2);
  EXPECT_EQ(x.Value("combwatch_frames_dropped_total", {{"reason", "wrong_format"}}), 1);
  EXPECT_EQ(x.Value("combwatch_can_frames_total", {}), 100);
  EXPECT_EQ(x.Value("combwatch_can_errors_total", {{"class", "bus_off"}}), 3);
  EXPECT_EQ(x.Value("combwatch_camera_reconnects_total", {}), 1);
  EXPECT_EQ(x.Value("combwatch_scans_total", {{"outcome", "interrupted"}, {"side", "config_side"}}), 1);
  EXPECT_EQ(x.Value("combwatch_pairs_skipped_total", {{"side", "config_side"}}), 4);
  EXPECT_EQ(x.Value("combwatch_mapping_jobs_total", {{"outcome", "done"}}), 1);
  EXPECT_EQ(x.Value("combwatch_mapping_jobs_total", {{"outcome", "failed"}}), 2);
  EXPECT_EQ(x.Value("combwatch_pair_registration_seconds_count", {}), 2);
  EXPECT_DOUBLE_EQ(x.Value("combwatch_pair_registration_seconds_sum", {}), 0.315);
  EXPECT_EQ(x.Value("combwatch_pair_registration_seconds_bucket", {{"le", "0.02"}}), 1);
  EXPECT_EQ(x.Value("combwatch_pair_registration_seconds_bucket", {{"le", "+Inf"}}), 2);
  EXPECT_EQ(x.Value("combwatch_component_status", {{"component", "mount"}}), 2);
  EXPECT_EQ(x.Value("combwatch_driver_up", {{"driver", "camera"}}), 1);
  EXPECT_EQ(x.Value("combwatch_driver_up", {{"driver", "positions"}}), 0);
  EXPECT_EQ(x.Value("combwatch_scan_in_progress", {}), 1);
  EXPECT_EQ(x.Value("combwatch_mapping_queue_depth", {}), 3);
}

TEST(MetricsExporter, PublishHealthSetsEveryComponent) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  HealthInputs in;  // no scan yet: scan components STALE; drivers down for 0 s: WARN
  HealthReport report = EvaluateHealth(in, HealthThresholds{});
  e->PublishHealth(report);
  const Exposition x = Exposition::Parse(Scrape(*e));
  for (const ComponentHealth& c : report.components) {
    EXPECT_EQ(x.Value("combwatch_component_status", {{"component", ComponentName(c.component)}}),
              double(static_cast<int>(c.status)))
        << ComponentName(c.component);
  }
  EXPECT_EQ(x.Value("combwatch_component_status", {{"component", "registration"}}), 3);
  for (const RuleVerdict& v : report.rules) {
    EXPECT_EQ(x.Value("combwatch_health_rule_status", {{"rule", HealthRuleName(v.rule)}}),
              double(static_cast<int>(v.status)))
        << HealthRuleName(v.rule);
  }
  EXPECT_EQ(x.Value("combwatch_health_rule_status", {{"rule", "registration_success"}}), 3);

  // A drift the rules rate ERROR: its status is 2 and its value the figure.
  in.last_scan = Distinct().summary;
  in.last_scan->forward = {20, 1.0, {1.92, 0}};
  in.now_ns = in.last_scan_completed_ns = 1'000'000'000'000;
  e->PublishHealth(EvaluateHealth(in, HealthThresholds{}));
  const Exposition y = Exposition::Parse(Scrape(*e));
  EXPECT_EQ(y.Value("combwatch_health_rule_status", {{"rule", "odometry_drift"}, {"component", "odometry"}}), 2);
  EXPECT_DOUBLE_EQ(y.Value("combwatch_health_rule_value", {{"rule", "odometry_drift"}}), 1.92);
  EXPECT_EQ(y.Value("combwatch_component_status", {{"component", "odometry"}}), 2);
}

TEST(MetricsExporter, LabelsFromOutsideStayBounded) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  for (int i = 0; i < 40; ++i) e->AddCanErrors("class" + std::to_string(i), 1);
  const Exposition x = Exposition::Parse(Scrape(*e));
  EXPECT_LE(x.Count("combwatch_can_errors_total"), kMaxLabelValues);
  EXPECT_GE(x.Value("combwatch_can_errors_total", {{"class", "other"}}), 40 - double(kMaxLabelValues));
}

TEST(MetricsExporter, OnlyGetMetricsAnswersAndNothingChangesState) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  e->PublishScan(Distinct(), 10, 5'000'000'000);
  const std::string before = Exposition::Parse(Scrape(*e)).Combwatch();
  struct Probe { std::string method, target; int status; };
  // civetweb alone would answer /metricsx and /metrics/x with the exposition
  // (prefix match) and POST with 404; the exporter's request filter makes it strict.
  for (const Probe& p : {Probe{"GET", "/", 404}, Probe{"GET", "/metricsx", 404}, Probe{"GET", "/metrics/x", 404},
                         Probe{"GET", "/debug", 404}, Probe{"GET", "/metrics?name=x", 200},
                         Probe{"HEAD", "/metrics", 405}, Probe{"POST", "/metrics", 405},
                         Probe{"PUT", "/metrics", 405}, Probe{"DELETE", "/metrics", 405},
                         Probe{"POST", "/", 404}}) {
    auto r = HttpRequest("127.0.0.1", e->port(), p.method, p.target, p.method == "GET" ? "" : "x=1");
    ASSERT_TRUE(r.ok()) << p.method << " " << p.target << ": " << r.error().message;
    EXPECT_EQ(r->status, p.status) << p.method << " " << p.target;
    if (p.status == 405) {
      EXPECT_EQ(r->headers["allow"], "GET");
    }
  }
  EXPECT_EQ(Exposition::Parse(Scrape(*e)).Combwatch(), before);
}

// Pages beside /metrics: exactly the prefix and what lies below it goes to
// the handler, which sees the target as sent; GET and HEAD only; a file is
// streamed (HEAD: its length, no body); a throwing handler is a 500, and
// /metrics stays as it was.
TEST(MetricsExporter, PagesBesideMetricsGoToTheirHandlerAndNothingElse) {
  const fs::path dir = testing::TempDir("exporter_pages");
  const std::string payload(200000, 'x');  // several 64 KiB chunks
  { std::ofstream(dir / "big.txt") << payload; }
  std::mutex seen_mutex;
  std::vector<std::string> seen;
  MetricsOptions o;
  o.bind = "127.0.0.1:0";
  o.pages.push_back({"/scans", [&](const std::string& target) {
                       {
                         std::lock_guard<std::mutex> lock(seen_mutex);
                         seen.push_back(target);
                       }
                       HttpPage page;
                       if (target == "/scans/big") {
                         page.file = dir / "big.txt";
                       } else if (target == "/scans/throw") {
                         throw std::runtime_error("handler failed");
                       } else if (target == "/scans") {
                         page.status = 301;
                         page.location = "/scans/";
                       } else {
                         page.body = "page " + target;
                       }
                       return page;
                     }});
  auto created = MetricsExporter::Create(o);
  ASSERT_TRUE(created.ok()) << created.error().message;
  auto& e = *created;
  auto get = [&](const std::string& method, const std::string& target) {
    auto r = HttpRequest("127.0.0.1", e->port(), method, target, method == "POST" ? "x=1" : "");
    EXPECT_TRUE(r.ok()) << method << " " << target;
    return r.ok() ? *r : testing::HttpResponse{};
  };
  auto a = get("GET", "/scans/a%2e%2e/b?x=1");
  EXPECT_EQ(a.status, 200);
  EXPECT_EQ(a.body, "page /scans/a../b?x=1") << "decoded once, the query as sent";
  EXPECT_EQ(get("GET", "/scans/100%25%3f/x").body, "page /scans/100%25%3F/x") << "decodes once more to 100%?";
  auto moved = get("GET", "/scans");
  EXPECT_EQ(moved.status, 301);
  EXPECT_EQ(moved.headers["location"], "/scans/");
  auto big = get("GET", "/scans/big");
  EXPECT_EQ(big.status, 200);
  EXPECT_EQ(big.body, payload);
  auto head = get("HEAD", "/scans/big");
  EXPECT_EQ(head.status, 200);
  EXPECT_EQ(head.headers["content-length"], std::to_string(payload.size()));
  EXPECT_TRUE(head.body.empty());
  EXPECT_EQ(get("GET", "/scans/throw").status, 500);
  auto post = get("POST", "/scans/a");
  EXPECT_EQ(post.status, 405);
  EXPECT_EQ(post.headers["allow"], "GET, HEAD");
  {
    std::lock_guard<std::mutex> lock(seen_mutex);
    seen.clear();
  }
  for (const char* other : {"/scansx", "/scan", "/", "/metrics/scans"}) EXPECT_EQ(get("GET", other).status, 404) << other;
  {
    std::lock_guard<std::mutex> lock(seen_mutex);
    EXPECT_TRUE(seen.empty()) << "the handler saw " << seen.front();
  }
  EXPECT_EQ(get("GET", "/metrics").status, 200);
  auto head_metrics = get("HEAD", "/metrics");
  EXPECT_EQ(head_metrics.status, 405);
  EXPECT_TRUE(head_metrics.body.empty()) << "a reply to HEAD has no body";
  auto head_unknown = get("HEAD", "/nothing");
  EXPECT_EQ(head_unknown.status, 404);
  EXPECT_TRUE(head_unknown.body.empty());

  MetricsOptions bad = o;
  bad.pages.push_back(o.pages.front());
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  bad.pages = {{"/metrics", o.pages.front().handler}};
  EXPECT_FALSE(bad.IsValid(&why));
  bad.pages = {{"/scans/", o.pages.front().handler}};
  EXPECT_FALSE(bad.IsValid(&why));
}

TEST(MetricsExporter, BindErrorsComeBackAsValues) {
  auto first = Exporter();
  ASSERT_TRUE(first);
  auto again = MetricsExporter::Create("127.0.0.1:" + std::to_string(first->port()), "1");
  ASSERT_FALSE(again.ok());
  EXPECT_NE(again.error().message.find("cannot listen on 127.0.0.1:"), std::string::npos) << again.error().message;
  auto bad = MetricsExporter::Create("localhost", "1");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("must be host:port"), std::string::npos) << bad.error().message;
  auto big = MetricsExporter::Create("127.0.0.1:70000", "1");
  EXPECT_FALSE(big.ok());
  MetricsOptions o;
  o.registration_buckets = {0.1, 0.05};
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(MetricsExporter, ExpositionPassesPromtoolCheckMetrics) {
  if (std::system("command -v promtool > /dev/null 2>&1") != 0) GTEST_SKIP() << "promtool not installed";
  auto e = Exporter();
  ASSERT_TRUE(e);
  e->PublishScan(Distinct(), 10, 5'000'000'000);
  e->AddFramesDropped("incomplete", 1);
  e->AddCanErrors("bus_off", 1);
  e->ObservePairRegistration(0.02);
  e->PublishHealth(EvaluateHealth(HealthInputs{}, HealthThresholds{}));
  e->SetDriverUp("camera", true);
  const std::filesystem::path dir = testing::TempDir("promtool-metrics");
  const std::filesystem::path file = dir / "exposition.txt";
  std::ofstream(file) << Scrape(*e);
  const std::string cmd = "promtool check metrics < '" + file.string() + "' > '" + (dir / "out.txt").string() + "' 2>&1";
  const int rc = std::system(cmd.c_str());
  std::ifstream out(dir / "out.txt");
  const std::string text((std::istreambuf_iterator<char>(out)), std::istreambuf_iterator<char>());
  EXPECT_EQ(rc, 0) << text;
  EXPECT_EQ(text, "") << "promtool lint findings";
}

// combwatch_scan_info: one series, the last scan's id verbatim (the report
// URL needs it), replaced by the next scan and set again by a restore.
TEST(MetricsExporter, ScanInfoNamesTheLastScanOnly) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  auto infos = [&] {
    std::vector<std::string> ids;
    for (const auto& s : Exposition::Parse(e->Exposition()).samples)
      if (s.name == "combwatch_scan_info") {
        EXPECT_EQ(s.value, 1.0);
        ids.push_back(s.labels.at("scan_id"));
      }
    return ids;
  };
  EXPECT_TRUE(infos().empty()) << "no scan yet, no id";
  Diagnosis d = Distinct();
  e->PublishScan(d, 10, 5'000'000'000);
  EXPECT_EQ(infos(), std::vector<std::string>{"scan-7"});
  d.scan_id = "sim-A-20261218T101500Z-2";
  e->PublishScan(d, 10, 6'000'000'000);
  EXPECT_EQ(infos(), std::vector<std::string>{"sim-A-20261218T101500Z-2"}) << "verbatim, and the old one gone";
  e->RestoreScan("restored-1", d.summary, 10, 7'000'000'000);
  EXPECT_EQ(infos(), std::vector<std::string>{"restored-1"});
}

TEST(MetricsExporter, MetricNamesMatchTheExposition) {
  auto e = Exporter();
  ASSERT_TRUE(e);
  e->PublishScan(Distinct(), 10, 5'000'000'000);
  e->AddFramesDropped("incomplete", 1);
  e->AddCanErrors("bus_off", 1);
  e->PublishHealth(EvaluateHealth(HealthInputs{}, HealthThresholds{}));
  e->SetDriverUp("camera", true);
  const Exposition x = Exposition::Parse(e->Exposition());
  std::set<std::string> exposed;
  for (const auto& s : x.samples) {
    if (s.name.rfind("combwatch_", 0) != 0) continue;
    std::string n = s.name;
    for (const char* suffix : {"_bucket", "_sum", "_count"}) {
      const std::string base = n.substr(0, n.size() - std::strlen(suffix));
      if (n.size() > std::strlen(suffix) && n.compare(n.size() - std::strlen(suffix), std::string::npos, suffix) == 0 &&
          base == "combwatch_pair_registration_seconds") {
        n = base;
      }
    }
    exposed.insert(n);
  }
  const auto names = MetricsExporter::MetricNames();
  EXPECT_EQ(exposed, std::set<std::string>(names.begin(), names.end()));
  // Every series carries robot and side.
  for (const auto& s : x.samples) {
    if (s.name.rfind("combwatch_", 0) != 0) continue;
    EXPECT_TRUE(s.labels.count("robot") && s.labels.count("side")) << s.name;
  }
}

}  // namespace
}  // namespace combwatch
