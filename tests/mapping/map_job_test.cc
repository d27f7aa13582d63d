#include "core/mapping/map_job.h"

#include <atomic>
#include <fstream>
#include <set>
#include <sstream>

#include <gtest/gtest.h>

#include "diagnostics/evaluate.h"
#include "sim/sim.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

// One simulated small scan shared by the tests of this file.
const fs::path& SmallScan() {
  static const fs::path dir = [] {
    const fs::path d = testing::TempDir("map_small") / "scan";
    auto o = sim::SimOptions::Preset("small");
    EXPECT_TRUE(o.ok());
    Status st = sim::WriteSimScan(*o, d, 2);
    EXPECT_TRUE(st.ok()) << st.error().message;
    return d;
  }();
  return dir;
}

MapJobOptions Options() {
  MapJobOptions o;
  o.mapping.threads = 2;
  return o;
}

TEST(MapJob, SmallPresetMapsBetterThanOdometry) {
  auto scan = LoadScan(SmallScan());
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  auto r = RunMapping(*scan, Options());
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->graph.node_frame.size(), 24u);
  EXPECT_EQ(r->intra.candidates, 21u);  // 3 rows of 8, N_r = 1
  EXPECT_GT(r->intra.success, 18u);
  EXPECT_GT(r->inter.success, 10u);
  ASSERT_TRUE(r->e_odometry && r->e_optimised);
  EXPECT_LT(*r->e_optimised, *r->e_odometry);

  std::map<int, Affine2> poses;
  for (size_t n = 0; n < r->solution.poses.size(); ++n)
    poses[scan->frames[r->graph.node_frame[n]].index] = r->solution.poses[n];
  auto ev = EvaluatePoses(*scan, poses);
  ASSERT_TRUE(ev.ok()) << ev.error().message;
  EXPECT_LT(ev->map_rms_px, 1.0);
  EXPECT_LT(ev->map_rms_px, ev->odometry_rms_px);
  EXPECT_LE(ev->map_aligned_rms_px, ev->map_rms_px + 1e-9);

  // Relative to frame 0 one frame's error spreads to all: the truth moved
  // by a global affine with frame 0 alone scaled by 2e-3 is off everywhere
  // relative to frame 0, and off in frame 0 only after the global fit.
  std::map<int, Affine2> moved;
  const Affine2 global{1.001, 0.002, 5, -0.002, 0.999, -3};
  for (const auto& [index, pose] : poses) moved[index] = global * scan->truth[size_t(index)];
  const int first = moved.begin()->first;
  moved[first] = moved[first] * Affine2{1.002, 0, 0, 0, 1.002, 0};
  auto aligned = EvaluatePoses(*scan, moved);
  ASSERT_TRUE(aligned.ok());
  EXPECT_GT(aligned->map_rms_px, 1.0);
  EXPECT_LT(aligned->map_aligned_rms_px, 0.5 * aligned->map_rms_px);

  // poses.csv round-trips through the reader evaluate uses.
  const fs::path out = testing::TempDir("map_small_out");
  {
    std::ofstream f(out / "poses.csv");
    f << PosesCsv(*scan, *r);
  }
  auto back = ReadPoseCsv(out / "poses.csv");
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_TRUE(back->issues.empty());
  ASSERT_EQ(back->poses.size(), 24u);
  ASSERT_TRUE(back->poses[5]);
  EXPECT_NEAR(back->poses[5]->tx, poses[5].tx, 1e-6);

  const nlohmann::json report = MapReport(*scan, *r, Options());
  EXPECT_EQ(report["format"], kMapFormat);
  // E at half resolution by default, odometry's from the same pass.
  EXPECT_EQ(report["consistency"]["pyramid_level"].get<int>(), 1);
  EXPECT_EQ(report["edges"]["intra"]["success"].get<size_t>(), r->intra.success);
  EXPECT_EQ(report["edges"]["in_graph"].get<size_t>(), r->intra.success + r->inter.success);
}

TEST(MapJob, RecoveryHookRunsOnLostInterRowPairsOnly) {
  auto scan = LoadScan(SmallScan());
  ASSERT_TRUE(scan.ok());
  // Without recovery, to know which inter-row pairs the KLT loses.
  MapJobOptions plain = Options();
  plain.mapping.inter_klt.max_iterations = 20;  // a KLT that loses pairs
  plain.consistency = false;
  auto base = RunMapping(*scan, plain);
  ASSERT_TRUE(base.ok());
  ASSERT_GT(base->inter.failed, 0u);

  // A hook of our own: the full-budget KLT from the same start.
  std::atomic<int> calls{0};
  MapJobOptions o = plain;
  o.mapping.recover_name = "test-hook";
  o.mapping.recover = [&](const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& start) {
    ++calls;
    KltOptions k = MappingOptions{}.inter_klt;
    return std::optional<KltResult>(RegisterPair(fi, fj, start, k));
  };
  auto r = RunMapping(*scan, o);
  ASSERT_TRUE(r.ok());
  EXPECT_EQ(size_t(calls.load()), base->inter.failed);
  EXPECT_EQ(r->inter.recovery_tried, base->inter.failed);
  EXPECT_GT(r->inter.recovered, 0u);
  EXPECT_EQ(r->inter.success, base->inter.success + r->inter.recovered);
  EXPECT_EQ(r->intra.recovery_tried, 0u);
  const std::string edges = EdgesCsv(*r);
  size_t named = 0;
  for (size_t p = edges.find(",test-hook,"); p != std::string::npos; p = edges.find(",test-hook,", p + 1)) ++named;
  EXPECT_EQ(named, r->inter.recovered);
  EXPECT_EQ(MapReport(*scan, *r, o)["edges"]["inter"]["recovered"].get<size_t>(), r->inter.recovered);
}

TEST(MapJob, MissingFrameIsAnIssueNotAFailure) {
  const fs::path dir = testing::TempDir("map_missing") / "scan";
  fs::copy(SmallScan(), dir, fs::copy_options::recursive);
  fs::remove(dir / "frames" / "frame_000009.png");
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok());
  MapJobOptions o = Options();
  o.mapping.cache_frames = 2;  // smallest cache: frames are prepared again, results unchanged
  auto r = RunMapping(*scan, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  bool named = false;
  for (const auto& issue : r->issues) named |= issue.ToString().find("frame_000009.png") != std::string::npos;
  EXPECT_TRUE(named);
  EXPECT_EQ(r->graph.node_frame.size(), 23u);  // LoadScan left the frame out
  for (const MapPair& p : r->graph.pairs) EXPECT_TRUE(p.i != 9 && p.j != 9);
  EXPECT_GT(r->graph.frames_prepared, 23u);  // the small cache prepared frames again
}

// Two long rows: row by row, a row's frames wait a whole row for their
// inter-row pairs (20 frames); column by column only a few frames per row are
// alive at once. With a cache of 8 the planned order prepares every frame
// once, and the results do not depend on the cache.
TEST(MapJob, EachFrameIsPreparedOnceWhenThePlanFits) {
  const fs::path dir = testing::TempDir("map_long_rows") / "scan";
  auto so = sim::SimOptions::Preset("small");
  ASSERT_TRUE(so.ok());
  so->gantry.rows = 2;
  so->gantry.cols = 20;
  ASSERT_TRUE(sim::WriteSimScan(*so, dir, 1).ok());
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  MapJobOptions o = Options();
  o.mapping.cache_frames = 8;
  auto small = RunMapping(*scan, o);
  ASSERT_TRUE(small.ok()) << small.error().message;
  EXPECT_EQ(small->graph.frames_prepared, 40u);
  EXPECT_LE(small->graph.planned_peak_frames, 8u);
  o.mapping.cache_frames = 64;
  auto large = RunMapping(*scan, o);
  ASSERT_TRUE(large.ok());
  EXPECT_EQ(large->graph.frames_prepared, 40u);
  ASSERT_EQ(small->graph.pairs.size(), large->graph.pairs.size());
  for (size_t q = 0; q < small->graph.pairs.size(); ++q) {
    EXPECT_EQ(small->graph.pairs[q].klt.success, large->graph.pairs[q].klt.success) << q;
    EXPECT_EQ(small->graph.pairs[q].klt.T.ToArray(), large->graph.pairs[q].klt.T.ToArray()) << q;
  }
  o.mapping.cache_frames = 2;
  auto tiny = RunMapping(*scan, o);
  ASSERT_TRUE(tiny.ok());
  EXPECT_GT(tiny->graph.frames_prepared, 40u);
}

// The plan on serpentine layouts with every row boundary overlapping (no
// images needed): many long rows go column by column, about one frame per
// row alive; many short rows go row by row, about a row alive.
TEST(MapJob, PlannedOrderKeepsFewFramesAlive) {
  auto layout = [](int rows, int cols) {
    Scan scan;
    scan.meta.width = 1920;
    scan.meta.height = 1080;
    scan.meta.mm_to_px = {1, 0, 0, 1};
    int index = 0;
    for (int r = 0; r < rows; ++r)
      for (int c = 0; c < cols; ++c) {
        const double x = 480.0 * (r % 2 == 0 ? c : cols - 1 - c);
        scan.frames.push_back({index, int64_t(index) * 1000, "f.png"});
        scan.frame_position_mm.push_back(std::array<double, 2>{x, 864.0 * r});
        ++index;
      }
    auto g = BuildCandidatePairs(scan, MappingOptions{});
    EXPECT_TRUE(g.ok());
    return PlannedPeakFrames(*g, 0, g->pairs.size());
  };
  EXPECT_LE(layout(20, 450), 24u);   // the hive layout: 20 rows of 450
  EXPECT_LE(layout(150, 60), 64u);   // 150 rows of 60
  EXPECT_LE(layout(3, 8), 11u);      // the small preset
}

TEST(MapJob, PosesCsvDefectsNameFileAndLineAndTheRestIsRead) {
  const fs::path d = testing::TempDir("poses_bad");
  auto write = [&](const std::string& text) {
    std::ofstream(d / "poses.csv") << text;
    return ReadPoseCsv(d / "poses.csv");
  };
  auto bad_header = write("index,a,b\n");
  ASSERT_FALSE(bad_header.ok());
  EXPECT_NE(bad_header.error().message.find("poses.csv:1"), std::string::npos) << bad_header.error().message;
  // A bad row is an issue naming its line; the good rows are kept.
  auto only_issue = [](const Result<PoseTable>& t, const std::string& want) {
    ASSERT_TRUE(t.ok()) << t.error().message;
    ASSERT_EQ(t->issues.size(), 1u);
    EXPECT_NE(t->issues[0].ToString().find(want), std::string::npos) << t->issues[0].ToString();
    ASSERT_GE(t->poses.size(), 1u);
    EXPECT_TRUE(t->poses[0]);
  };
  only_issue(write("index,a,b,tx,c,d,ty\n0,1,0,0,0,1,0\n1,1,0,x,0,1,0\n"), "poses.csv:3");
  only_issue(write("index,a,b,tx,c,d,ty\n0,1,0,0,0,1,0\n0,1,0,0,0,1,0\n"), "not increasing");
  only_issue(write("index,a,b,tx,c,d,ty\n0,1,0,0,0,1,0\n1,0,0,0,0,0,0\n"), "singular pose");
  EXPECT_FALSE(ReadPoseCsv(d / "absent.csv").ok());
}

// Rows 1 and 2 are adjacent in capture order but 300 px apart on an 80 px
// high frame (a scan resumed further down): no inter-row candidates between
// them, while the overlapping rows 0-1 and 2-3 keep theirs.
TEST(MapJob, RowsWithoutOverlapHaveNoInterRowCandidates) {
  Scan scan;
  scan.meta.width = 100;
  scan.meta.height = 80;
  scan.meta.mm_to_px = {1, 0, 0, 1};
  const double row_y[] = {0, 60, 360, 420};
  int index = 0;
  for (int r = 0; r < 4; ++r) {
    for (int c = 0; c < 4; ++c) {
      const double x = r % 2 == 0 ? 50.0 * c : 50.0 * (3 - c);
      scan.frames.push_back({index, int64_t(index) * 1000, "f.png"});
      scan.frame_position_mm.push_back(std::array<double, 2>{x, row_y[r]});
      ++index;
    }
  }
  auto g = BuildCandidatePairs(scan, MappingOptions{});
  ASSERT_TRUE(g.ok()) << g.error().message;
  ASSERT_EQ(g->rows.rows.size(), 4u);
  std::set<std::pair<int, int>> row_pairs;
  size_t inter = 0;
  for (const auto& p : g->pairs) {
    if (p.kind != PairKind::kInter) continue;
    ++inter;
    row_pairs.insert({g->rows.row_of[size_t(p.i)], g->rows.row_of[size_t(p.j)]});
  }
  EXPECT_GT(inter, 0u);
  EXPECT_EQ(row_pairs, (std::set<std::pair<int, int>>{{0, 1}, {2, 3}}));
}

TEST(MapJob, InvalidOptionsAreRejected) {
  MapJobOptions o;
  o.mapping.inter_neighbours = -1;
  std::string why;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("inter_neighbours"), std::string::npos);
  o = MapJobOptions{};
  o.mapping.preprocess.levels = 1;  // the inter-row KLT needs 3
  EXPECT_FALSE(o.IsValid(&why));
}

}  // namespace
}  // namespace combwatch
