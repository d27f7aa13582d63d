// The exporter scraped by Debian's real Prometheus server: the values the
// Prometheus HTTP API returns equal the Diagnosis of a simulated scan
// (`combwatch sim --preset small` + DiagnoseScan), and every dashboard
// expression is valid PromQL that the server evaluates. Skips without
// `prometheus` on PATH.
#include <gtest/gtest.h>

#include <chrono>
#include <cmath>
#include <fstream>
#include <regex>

#include "diagnostics/metrics/metrics.h"
#include "sim/sim.h"
#include "tests/support/prometheus_server.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

using testing::PrometheusServer;

void ExpectValue(PrometheusServer& prom, const std::string& query, double want) {
  auto r = prom.Query(query);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->size(), 1u) << query;
  EXPECT_NEAR((*r)[0].value, want, 1e-12 + 1e-12 * std::abs(want)) << query;
}

TEST(PrometheusEndToEnd, ScrapedGaugesEqualTheDiagnosisOfASimScan) {
  if (!PrometheusServer::Available()) GTEST_SKIP() << "prometheus not installed";
  const auto dir = testing::TempDir("prom-e2e");
  auto preset = sim::SimOptions::Preset("small");
  ASSERT_TRUE(preset.ok());
  sim::SimOptions so = *preset;
  so.scan_id = "e2e-small";
  ASSERT_TRUE(sim::WriteSimScan(so, dir / "scan", 2).ok());
  auto scan = LoadScan(dir / "scan");
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  DiagnoseOptions dopt;
  dopt.threads = 2;
  auto diagnosis = DiagnoseScan(*scan, dopt);
  ASSERT_TRUE(diagnosis.ok()) << diagnosis.error().message;
  const Diagnosis& d = *diagnosis;
  ASSERT_GT(d.summary.pairs, 0u);

  MetricsOptions mo;
  mo.bind = "127.0.0.1:0";
  mo.robot = "e2e-robot";  // the exporter's labels, whatever the scan's scan.json says
  mo.side = "e2e-side";
  auto exporter = MetricsExporter::Create(mo);
  ASSERT_TRUE(exporter.ok()) << exporter.error().message;
  const double duration =
      double(scan->frames.back().timestamp_ns - scan->frames.front().timestamp_ns) * 1e-9;
  const int64_t completed_ns = 1'765'000'000'000'000'000;
  (*exporter)->PublishScan(d, duration, completed_ns);

  testing::PrometheusServerOptions po;
  po.targets = {(*exporter)->address()};
  po.work_dir = dir;
  auto prom = PrometheusServer::Start(po);
  ASSERT_TRUE(prom.ok()) << prom.error().message;
  auto first = (*prom)->WaitForQuery("combwatch_scan_frames", 30000);
  ASSERT_TRUE(first.ok()) << first.error().message;
  const std::string robot = mo.robot;
  const std::string side = mo.side;
  EXPECT_EQ((*first)[0].labels.at("robot"), robot);
  EXPECT_EQ((*first)[0].labels.at("side"), side);

  PrometheusServer& p = **prom;
  const std::string sel = "robot=\"" + robot + "\",side=\"" + side + "\"";
  const ScanSummary& s = d.summary;
  ExpectValue(p, "combwatch_scan_frames{" + sel + "}", double(s.frames));
  ExpectValue(p, "combwatch_scan_pairs{" + sel + ",kind=\"intra\"}", double(s.pairs));
  ExpectValue(p, "combwatch_scan_pairs{" + sel + ",kind=\"intra_visible\"}", double(s.visible_pairs));
  ExpectValue(p, "combwatch_scan_registration_success_ratio{" + sel + ",kind=\"intra\"}", s.success_ratio);
  ExpectValue(p, "combwatch_scan_registration_success_ratio{" + sel + ",kind=\"intra_visible\"}",
              s.success_ratio_visible);
  ExpectValue(p, "combwatch_scan_registration_success_ratio{" + sel + ",kind=\"intra_criterion\"}", s.criterion_ratio);
  const std::pair<const char*, const Stats*> axes[] = {
      {"x", &s.correction_x}, {"y", &s.correction_y}, {"norm", &s.correction_norm}};
  for (const auto& [axis, st] : axes) {
    const std::string a = std::string(",axis=\"") + axis + "\"";
    ExpectValue(p, "combwatch_scan_odometry_correction_pixels{" + sel + a + ",stat=\"median\"}", st->median);
    ExpectValue(p, "combwatch_scan_odometry_correction_pixels{" + sel + a + ",stat=\"mean\"}", st->mean);
    ExpectValue(p, "combwatch_scan_odometry_correction_pixels{" + sel + a + ",stat=\"p95\"}", st->p95);
    ExpectValue(p, "combwatch_scan_odometry_correction_meters{" + sel + a + ",stat=\"median\"}",
                st->median * s.pixel_size_um * 1e-6);
  }
  ExpectValue(p, "combwatch_scan_drift_pixels_per_step{" + sel + ",axis=\"x\",direction=\"forward\"}",
              s.forward.drift_px_per_step[0]);
  ExpectValue(p, "combwatch_scan_drift_pixels_per_step{" + sel + ",axis=\"y\",direction=\"forward\"}",
              s.forward.drift_px_per_step[1]);
  ExpectValue(p, "combwatch_scan_drift_pixels_per_step{" + sel + ",axis=\"x\",direction=\"reverse\"}",
              s.reverse.drift_px_per_step[0]);
  ExpectValue(p, "combwatch_scan_drift_pixels_per_step{" + sel + ",axis=\"y\",direction=\"reverse\"}",
              s.reverse.drift_px_per_step[1]);
  ExpectValue(p, "combwatch_scan_affine_deviation{" + sel + ",stat=\"median\"}", s.affine_deviation.median);
  ExpectValue(p, "combwatch_scan_rotation_radians{" + sel + "}", s.rotation_rad.median);
  ExpectValue(p, "combwatch_scan_scale_deviation{" + sel + "}", s.scale_deviation.median);
  ExpectValue(p, "combwatch_scan_shear{" + sel + "}", s.shear.median);
  ExpectValue(p, "combwatch_scan_duration_seconds{" + sel + "}", duration);
  ExpectValue(p, "combwatch_scan_completed_timestamp_seconds{" + sel + "}", double(completed_ns) * 1e-9);
  ExpectValue(p, "combwatch_scans_total{" + sel + ",outcome=\"complete\"}", 1);
  ExpectValue(p, "up{job=\"combwatch\"}", 1);

  // Every dashboard expression is PromQL the server accepts.
  std::ifstream in(std::string(COMBWATCH_SOURCE_DIR) + "/diagnostics/dashboards/combwatch.json");
  const nlohmann::json dash = nlohmann::json::parse(in, nullptr, false);
  ASSERT_FALSE(dash.is_discarded());
  size_t checked = 0, joined = 0;
  for (const auto& panel : dash["panels"]) {
    for (const auto& t : panel["targets"]) {
      std::string e = t["expr"].get<std::string>();
      e = std::regex_replace(e, std::regex(R"(\$(robot|side))"), ".*");
      auto r = p.Query(e);
      EXPECT_TRUE(r.ok()) << panel["title"] << ": " << (r.ok() ? "" : r.error().message);
      ++checked;
      // The last-scan panel's series names the scan its data link opens.
      if (r.ok() && e.find("group_left(scan_id)") != std::string::npos) {
        ASSERT_EQ(r->size(), 1u) << e;
        EXPECT_EQ((*r)[0].labels.at("scan_id"), "e2e-small") << e;
        EXPECT_NEAR((*r)[0].value, double(completed_ns) * 1e-6, 1.0) << "ms, for dateTimeAsIso";
        ++joined;
      }
    }
  }
  EXPECT_GT(checked, 10u);
  EXPECT_EQ(joined, 1u) << "the last-scan panel";
}

}  // namespace
}  // namespace combwatch
