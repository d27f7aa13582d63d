#include "diagnostics/stream.h"

#include <gtest/gtest.h>

#include <atomic>

#include "sim/sim.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

Scan SmallScan(const std::string& name) {
  const auto dir = testing::TempDir(name) / "scan";
  Status st = sim::WriteSimScan(*sim::SimOptions::Preset("small"), dir, 2);
  EXPECT_TRUE(st.ok()) << (st.ok() ? "" : st.error().message);
  auto scan = LoadScan(dir);
  EXPECT_TRUE(scan.ok());
  return std::move(scan).value();
}

DiagnoseOptions TwoThreads() {
  DiagnoseOptions o;
  o.threads = 2;
  o.heatmaps = HeatmapSource::kNone;
  return o;
}

// Frames from memory, as the daemon hands them over.
StreamFrame InMemory(const Scan& scan, size_t k) {
  StreamFrame f;
  f.entry = scan.frames[k];
  f.position_mm = scan.frame_position_mm[k];
  auto image = LoadFrameImage(scan, k);
  EXPECT_TRUE(image.ok());
  cv::Mat m = image.ok() ? *image : cv::Mat();
  f.image = [m]() -> Result<cv::Mat> { return m; };
  return f;
}

TEST(DiagnosisStream, InMemoryFramesGiveExactlyTheBatchDiagnosis) {
  const Scan scan = SmallScan("stream_equal");
  auto batch = DiagnoseScan(scan, TwoThreads());
  ASSERT_TRUE(batch.ok());
  auto stream = DiagnosisStream::Create(scan.meta, TwoThreads());
  ASSERT_TRUE(stream.ok());
  for (size_t k = 0; k < scan.frames.size(); ++k) (*stream)->AddFrame(InMemory(scan, k));
  auto d = (*stream)->Finish(scan);
  ASSERT_TRUE(d.ok());
  ASSERT_EQ(d->pairs.size(), batch->pairs.size());
  for (size_t p = 0; p < d->pairs.size(); ++p) {
    const PairDiagnosis &a = d->pairs[p], &b = batch->pairs[p];
    EXPECT_EQ(a.i, b.i);
    EXPECT_EQ(a.j, b.j);
    EXPECT_EQ(a.row, b.row);
    EXPECT_EQ(a.direction, b.direction);
    EXPECT_EQ(a.success, b.success);
    EXPECT_DOUBLE_EQ(a.klt.T.tx, b.klt.T.tx);
    EXPECT_DOUBLE_EQ(a.klt.T.ty, b.klt.T.ty);
  }
  EXPECT_DOUBLE_EQ(d->summary.success_ratio, batch->summary.success_ratio);
  EXPECT_DOUBLE_EQ(d->summary.correction_x.median, batch->summary.correction_x.median);
  EXPECT_EQ((*stream)->skipped_pairs(), 0u);
}

TEST(DiagnosisStream, OverloadSkipsPairsAndCountsThemButNeverBlocks) {
  const Scan scan = SmallScan("stream_skip");
  DiagnoseOptions o = TwoThreads();
  o.threads = 1;
  StreamOptions so;
  so.block_when_full = false;
  so.max_tasks = 1;  // one task at a time: frames arriving meanwhile are skipped
  std::atomic<int> measured{0};
  so.on_pair = [&](const PairDiagnosis&) { ++measured; };
  auto stream = DiagnosisStream::Create(scan.meta, o, so);
  ASSERT_TRUE(stream.ok());
  std::vector<StreamFrame> frames;
  for (size_t k = 0; k < scan.frames.size(); ++k) frames.push_back(InMemory(scan, k));
  for (auto& f : frames) (*stream)->AddFrame(std::move(f));
  auto d = (*stream)->Finish(scan);
  ASSERT_TRUE(d.ok());
  const size_t skipped = (*stream)->skipped_pairs();
  EXPECT_GT(skipped, 0u);
  // Every planned pair is either measured or skipped: nothing is lost silently.
  EXPECT_EQ(d->pairs.size() + skipped, size_t(3 * (7 + 6)));
  EXPECT_EQ(size_t(measured.load()), d->pairs.size());
}

TEST(DiagnosisStream, UnreadableFrameBecomesAnIssueAndItsPairsAreLeftOut) {
  const Scan scan = SmallScan("stream_bad");
  auto stream = DiagnosisStream::Create(scan.meta, TwoThreads());
  ASSERT_TRUE(stream.ok());
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    StreamFrame f = InMemory(scan, k);
    if (k == 3) f.image = []() -> Result<cv::Mat> { return Error{"decode failed"}; };
    (*stream)->AddFrame(std::move(f));
  }
  auto d = (*stream)->Finish(scan);
  ASSERT_TRUE(d.ok());
  ASSERT_EQ(d->issues.size(), 1u);
  EXPECT_NE(d->issues[0].message.find("decode failed"), std::string::npos);
  for (const auto& p : d->pairs) {
    EXPECT_NE(p.i, scan.frames[3].index);
    EXPECT_NE(p.j, scan.frames[3].index);
  }
  // Frame 3 is in the first row (8 frames, N_r = 2): it takes part in 4 pairs.
  EXPECT_EQ(d->pairs.size(), size_t(3 * 13 - 4));
}

TEST(RowTracker, MatchesTheSerpentine) {
  RowTracker rows(0.3, 100);
  EXPECT_EQ(rows.Add({0, 0}), 0);
  EXPECT_EQ(rows.Add({10, 0}), 0);
  EXPECT_EQ(rows.Add({20, 1}), 0);
  EXPECT_EQ(rows.Add({20, 80}), 1);  // y jump
  EXPECT_EQ(rows.Add({10, 80}), 1);
  EXPECT_EQ(rows.direction(0), 1);
  EXPECT_EQ(rows.direction(1), -1);
  EXPECT_EQ(rows.Add({20, 80}), 2);  // x reversed without a y jump
}

}  // namespace
}  // namespace combwatch
