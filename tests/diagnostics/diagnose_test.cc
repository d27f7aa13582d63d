#include "diagnostics/diagnose.h"

#include <gtest/gtest.h>

#include "diagnostics/evaluate.h"
#include "sim/sim.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

Scan WriteAndLoad(const sim::SimOptions& o, const std::string& name) {
  const auto dir = testing::TempDir(name) / "scan";
  Status st = sim::WriteSimScan(o, dir, 2);
  EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.error().message);
  auto scan = LoadScan(dir);
  EXPECT_TRUE(scan.ok()) << (scan.ok() ? "" : scan.error().message);
  return std::move(scan).value();
}

sim::SimOptions Small() { return *sim::SimOptions::Preset("small"); }

DiagnoseOptions TwoThreads() {
  DiagnoseOptions o;
  o.threads = 2;
  return o;
}

// Diagnoses with `o`; a failure of the call itself fails the test.
Diagnosis DiagnoseOk(const Scan& scan, const DiagnoseOptions& o = TwoThreads()) {
  auto d = DiagnoseScan(scan, o);
  EXPECT_TRUE(d.ok()) << (d.ok() ? "" : d.error().message);
  return d.ok() ? std::move(d).value() : Diagnosis{};
}

TEST(Diagnose, RowsFollowTheSerpentine) {
  const Scan scan = WriteAndLoad(Small(), "rows");
  const RowAssignment rows = AssignRows(scan, 0.3);
  const auto& g = Small().gantry;
  ASSERT_EQ(rows.rows.size(), size_t(g.rows));
  for (size_t r = 0; r < rows.rows.size(); ++r) {
    EXPECT_EQ(rows.rows[r].size(), size_t(g.cols));
    EXPECT_EQ(rows.row_direction[r], r % 2 == 0 ? 1 : -1);
  }
}

TEST(Diagnose, SmallPresetMeetsAccuracyTargets) {
  const Scan scan = WriteAndLoad(Small(), "small");
  const DiagnoseOptions o = TwoThreads();
  const Diagnosis d = DiagnoseOk(scan, o);
  EXPECT_TRUE(d.issues.empty());
  const ScanSummary& s = d.summary;
  EXPECT_EQ(s.pairs, size_t(3 * 7));
  EXPECT_GE(s.success_ratio_visible, 0.99);
  auto ev = Evaluate(scan, d);
  ASSERT_TRUE(ev.ok()) << ev.error().message;
  EXPECT_LE(ev->accepted_error.median, 0.05);
  EXPECT_EQ(ev->accepted_wrong, 0u);
  EXPECT_LT(ev->max_accepted_error, 1.0);
  // The correction is what odometry got wrong: the start error, measured.
  EXPECT_GT(ev->odometry_error.median, 0.3);
}

TEST(Diagnose, ScaleErrorShowsAsSignedDriftPerDirection) {
  sim::SimOptions o = Small();
  o.odometry = sim::OdometryErrorOptions{};
  o.odometry.scale_error_x = 0.01;  // reported steps 1 % long
  o.odometry.scale_error_y = 0;
  o.odometry.backlash_mm = 0;
  o.odometry.row_drift_mm = 0;
  o.odometry.noise_mm = 0;
  o.odometry.clock_offset_ms = 0;
  o.bees.coverage = 0.1;
  const Scan scan = WriteAndLoad(o, "drift");
  const Diagnosis d = DiagnoseOk(scan);
  const double step_px = o.gantry.width * (1 - o.gantry.overlap_x);
  // Odometry says the step is 1 % longer; the measured one is shorter by that:
  // the correction is -1 % of the step going forward and +1 % going back.
  EXPECT_NEAR(d.summary.forward.drift_px_per_step[0], -0.01 * step_px, 0.15);
  EXPECT_NEAR(d.summary.reverse.drift_px_per_step[0], 0.01 * step_px, 0.15);
  EXPECT_NEAR(d.summary.correction_x.median, 0.01 * step_px, 0.15);
}

// A bee carpet, with the simulator's heatmaps as weights and without any: the
// KLT's guards and the row's triangles must reject what they cannot measure
// rather than report it wrong. (With heatmap weights, seed 1 once accepted a
// pair 2.4 px wrong at 74 % occlusion: its usable pixels sat in one corner;
// the predicted-error guard rejects it.)
TEST(Diagnose, DenseBeesNeverReportAWrongSuccess) {
  const Scan scan = WriteAndLoad(*sim::SimOptions::Preset("dense"), "dense");
  for (HeatmapSource source : {HeatmapSource::kScan, HeatmapSource::kNone}) {
    DiagnoseOptions o = TwoThreads();
    o.heatmaps = source;
    const Diagnosis d = DiagnoseOk(scan, o);
    auto ev = Evaluate(scan, d);
    ASSERT_TRUE(ev.ok());
    EXPECT_EQ(ev->accepted_wrong, 0u) << HeatmapSourceName(source);
    EXPECT_GE(ev->accepted, ev->adjacent / 2) << HeatmapSourceName(source);  // and it still measures most of it
  }
}

TEST(Diagnose, JsonRoundTripKeepsTheContract) {
  const Scan scan = WriteAndLoad(Small(), "json");
  DiagnoseOptions o = TwoThreads();
  const Diagnosis d = DiagnoseOk(scan, o);
  const nlohmann::json j = ToJson(d);
  EXPECT_EQ(j["format"], "combwatch-diagnostics/1");
  EXPECT_EQ(j["scan_id"], scan.meta.scan_id);
  ASSERT_FALSE(j["pairs"].empty());
  for (const char* key : {"i", "j", "kind", "success", "iterations", "e_grad", "occlusion", "T", "correction_px",
                          "affine_deviation"}) {
    EXPECT_TRUE(j["pairs"][0].contains(key)) << key;
  }
  EXPECT_EQ(j["pairs"][0]["T"].size(), 6u);
  for (const char* axis : {"x", "y", "norm"})
    for (const char* stat : {"median", "mean", "std", "p95"})
      EXPECT_TRUE(j["summary"]["correction_px"][axis].contains(stat)) << axis << " " << stat;
  EXPECT_TRUE(j["summary"]["affine_deviation"].contains("median"));
  auto back = DiagnosisFromJson(j);
  ASSERT_TRUE(back.ok()) << back.error().message;
  ASSERT_EQ(back->pairs.size(), d.pairs.size());
  EXPECT_DOUBLE_EQ(back->pairs[3].klt.T.tx, d.pairs[3].klt.T.tx);
  EXPECT_EQ(back->summary.pairs, d.summary.pairs);
  EXPECT_DOUBLE_EQ(back->summary.correction_norm.median, d.summary.correction_norm.median);
  // The whole file, not three numbers: what is read back writes the same
  // diagnostics.json, through the text as the daemon writes it, too.
  EXPECT_EQ(ToJson(*back), j) << "written: " << j.dump().substr(0, 400) << "\nread back: " << ToJson(*back).dump().substr(0, 400);
  const nlohmann::json on_disk = nlohmann::json::parse(j.dump(1));
  auto again = DiagnosisFromJson(on_disk);
  ASSERT_TRUE(again.ok()) << again.error().message;
  EXPECT_EQ(ToJson(*again), on_disk);
  ASSERT_FALSE(back->summary.rows_detail.empty());
  EXPECT_EQ(back->summary.rows_detail.size(), d.summary.rows_detail.size());
  // Issues keep file and line.
  Diagnosis with_issues = d;
  with_issues.issues = {{"frames.csv", 12, "timestamp not increasing"}, {"heatmaps/0003.png", 0, "unreadable: x: y"}};
  auto issues = DiagnosisFromJson(ToJson(with_issues));
  ASSERT_TRUE(issues.ok());
  ASSERT_EQ(issues->issues.size(), 2u);
  EXPECT_EQ(issues->issues[0].file, "frames.csv");
  EXPECT_EQ(issues->issues[0].line, 12);
  EXPECT_EQ(issues->issues[1].message, "unreadable: x: y");
  EXPECT_EQ(ToJson(*issues), ToJson(with_issues));
  nlohmann::json bad_consistency = j;
  bad_consistency["pairs"][0]["consistency"] = "maybe";
  EXPECT_FALSE(DiagnosisFromJson(bad_consistency).ok());
  nlohmann::json bad = j;
  bad["format"] = "combwatch-diagnostics/9";
  EXPECT_FALSE(DiagnosisFromJson(bad).ok());
}

TEST(Diagnose, ContradictedTriangleRejectsItsPairs) {
  const Scan scan = WriteAndLoad(Small(), "triangle");
  DiagnoseOptions o = TwoThreads();
  const Diagnosis d = DiagnoseOk(scan, o);
  const RowAssignment rows = AssignRows(scan, o.row_change_fraction);
  const std::vector<PairDiagnosis> before = d.pairs;
  // A corroborated adjacent pair inside a row whose two triangles are complete
  // goes 3 px wrong while still passing the KLT criterion, as a registration
  // locked onto bees would.
  auto touches = [](const PairDiagnosis& p, const PairDiagnosis& v) {
    return p.row == v.row && (p.i == v.i || p.j == v.j || (p.j == v.i && p.step == 1) || (p.i == v.j && p.step == 1));
  };
  size_t victim = before.size();
  for (size_t k = 0; k < before.size() && victim == before.size(); ++k) {
    const PairDiagnosis& v = before[k];
    if (v.step != 1) continue;
    size_t neighbours = 0;
    bool all_good = true;
    for (const auto& p : before)
      if (touches(p, v)) {
        ++neighbours;
        all_good &= p.consistency == Consistency::kCorroborated;
      }
    // Two frames from a row's ends: the adjacent neighbours have another triangle.
    const auto& row = rows.rows[size_t(v.row)];
    size_t at = 0;
    while (at < row.size() && scan.frames[row[at]].index != v.i) ++at;
    const bool inner = at >= 2 && at + 3 < row.size();
    if (all_good && inner && neighbours == 5) victim = k;  // itself, 2 adjacent, 2 skip pairs
  }
  ASSERT_LT(victim, before.size()) << "no fully corroborated neighbourhood in the scan";
  std::vector<PairDiagnosis> pairs = before;
  pairs[victim].klt.T.tx += 3.0;
  ApplyRowConsistency(scan, rows, o, pairs);
  EXPECT_EQ(pairs[victim].consistency, Consistency::kContradicted);
  EXPECT_FALSE(pairs[victim].success);
  EXPECT_TRUE(pairs[victim].criterion);
  // Both triangles through the victim fail. Each blames the pairs no closing
  // triangle vouches for: the victim and the skip pair beside it. The two
  // adjacent neighbours close their other triangles and keep their
  // corroboration; the rest of the scan is untouched.
  size_t contradicted = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    if (touches(pairs[k], pairs[victim]) && (k == victim || pairs[k].step == 2)) {
      EXPECT_EQ(pairs[k].consistency, Consistency::kContradicted) << pairs[k].i << "-" << pairs[k].j;
      ++contradicted;
    } else {
      EXPECT_EQ(pairs[k].consistency, before[k].consistency) << pairs[k].i << "-" << pairs[k].j;
    }
  }
  EXPECT_EQ(contradicted, 3u);
  // Without the check the wrong pair would count.
  o.require_consistency = false;
  ApplyRowConsistency(scan, rows, o, pairs);
  EXPECT_TRUE(pairs[victim].success);
}

TEST(Diagnose, PairWithoutPassingPartnersIsNotCorroborated) {
  const Scan scan = WriteAndLoad(Small(), "uncorroborated");
  DiagnoseOptions o = TwoThreads();
  const Diagnosis d = DiagnoseOk(scan, o);
  const RowAssignment rows = AssignRows(scan, o.row_change_fraction);
  std::vector<PairDiagnosis> pairs = d.pairs;
  // Row 0: only the pair (f1, f2) passes the criterion.
  const int f1 = scan.frames[rows.rows[0][1]].index, f2 = scan.frames[rows.rows[0][2]].index;
  for (auto& p : pairs)
    if (p.row == 0 && !(p.i == f1 && p.j == f2)) p.criterion = p.klt.aligned = false;
  ApplyRowConsistency(scan, rows, o, pairs);
  for (const auto& p : pairs) {
    if (p.row != 0) continue;
    if (p.i == f1 && p.j == f2) {
      EXPECT_EQ(p.consistency, Consistency::kUncorroborated);
    }
    EXPECT_FALSE(p.success);
  }
}

TEST(Diagnose, UnpositionedAndBrokenFramesBecomeIssues) {
  const auto dir = testing::TempDir("broken") / "scan";
  ASSERT_TRUE(sim::WriteSimScan(Small(), dir, 2).ok());
  // Truncate one frame file: it is reported and its pairs are left out.
  std::filesystem::resize_file(dir / "frames" / "frame_000003.png", 100);
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok());
  const Diagnosis d = DiagnoseOk(*scan);
  bool reported = false;
  for (const auto& i : d.issues) reported |= i.ToString().find("frame_000003.png") != std::string::npos;
  EXPECT_TRUE(reported);
  for (const auto& p : d.pairs) {
    EXPECT_NE(p.i, 3);
    EXPECT_NE(p.j, 3);
  }
  EXPECT_GT(d.summary.pairs, 10u);
}

TEST(Diagnose, OptionsValidateThemselves) {
  DiagnoseOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why));
  o.neighbours = 0;
  EXPECT_FALSE(o.IsValid(&why));
  o = DiagnoseOptions{};
  o.klt.levels = 5;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("levels"), std::string::npos);
  o = DiagnoseOptions{};
  o.heatmaps = HeatmapSource::kOnnx;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(Stats, QuantilesAndMoments) {
  const Stats s = Stats::Of({4, 1, 3, 2, 5});
  EXPECT_DOUBLE_EQ(s.median, 3);
  EXPECT_DOUBLE_EQ(s.mean, 3);
  EXPECT_NEAR(s.std, std::sqrt(2.0), 1e-12);
  EXPECT_NEAR(s.p95, 4.8, 1e-12);
  EXPECT_EQ(Stats::Of({}).count, 0u);
}

}  // namespace
}  // namespace combwatch
