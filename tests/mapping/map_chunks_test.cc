// The mapping job in chunks (core/mapping/map_chunks.h): chunks registered
// in any order and with any thread count merge into the graph the local
// backend registers, and the solve gives the same poses; the merge refuses
// chunk sets that do not cover the candidates exactly once.
#include "core/io/atomic_file.h"
#include "core/mapping/map_chunks.h"

#include <fstream>

#include <gtest/gtest.h>

#include "core/mapping/map_job.h"
#include "sim/sim.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

std::string ReadText(const fs::path& p) {
  std::ifstream in(p);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

fs::path Scan(const std::string& name) {
  const fs::path d = testing::TempDir(name) / "scan";
  auto o = sim::SimOptions::Preset("small");
  EXPECT_TRUE(o.ok());
  Status st = sim::WriteSimScan(*o, d, 2);
  EXPECT_TRUE(st.ok()) << st.error().message;
  return d;
}

// As `combwatch map` builds it: the bee colony recovers lost inter-row pairs.
MapJobOptions Options(const combwatch::Scan& scan, int threads) {
  MapJobOptions o;
  o.mapping.threads = threads;
  EXPECT_TRUE(UseBeeColonyRecovery(scan.meta, &o.mapping).ok());
  return o;
}

TEST(MapChunks, ChunksInAnyOrderMergeIntoTheLocalMap) {
  const fs::path dir = Scan("chunks_equal");
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  auto local = RunMapping(*scan, Options(*scan, 2));
  ASSERT_TRUE(local.ok()) << local.error().message;
  ASSERT_GT(local->inter.recovery_tried, 0u);  // the recovery ran, so its determinism is covered too

  const size_t chunk = 7;
  const size_t chunks = ChunkCount(local->graph.pairs.size(), chunk);
  ASSERT_EQ(local->graph.pairs.size(), testing::SmallPresetMapCandidates());
  ASSERT_GT(chunks, 4u);
  std::vector<fs::path> files;
  for (size_t k = chunks; k-- > 0;) {  // last chunk first, alternating thread counts
    files.push_back(dir.parent_path() / ChunkFileName(k));
    Status st = RunMapChunk(*scan, Options(*scan, k % 2 ? 1 : 2).mapping, k, chunk, files.back());
    ASSERT_TRUE(st.ok()) << st.error().message;
  }
  auto merged = MergeChunkFiles(*scan, Options(*scan, 1).mapping, files);
  ASSERT_TRUE(merged.ok()) << merged.error().message;
  ASSERT_EQ(merged->pairs.size(), local->graph.pairs.size());
  for (size_t q = 0; q < merged->pairs.size(); ++q) {
    const MapPair &a = local->graph.pairs[q], &b = merged->pairs[q];
    EXPECT_EQ(a.registered, b.registered) << q;
    EXPECT_EQ(a.klt.success, b.klt.success) << q;
    EXPECT_EQ(a.klt.iterations, b.klt.iterations) << q;
    EXPECT_EQ(a.klt.e_grad, b.klt.e_grad) << q;  // bit for bit through the hex floats
    EXPECT_EQ(a.klt.T.ToArray(), b.klt.T.ToArray()) << q;
    EXPECT_EQ(a.recovered_by, b.recovered_by) << q;
    EXPECT_EQ(a.klt.failure, b.klt.failure) << q;
    EXPECT_EQ(a.overlap_box, b.overlap_box) << q;
    EXPECT_EQ(a.e_grad_odometry, b.e_grad_odometry) << q;
  }
  auto solved = SolveMapping(*scan, Options(*scan, 1), std::move(merged).value());
  ASSERT_TRUE(solved.ok()) << solved.error().message;
  EXPECT_EQ(EdgesCsv(*solved), EdgesCsv(*local));
  ASSERT_EQ(solved->solution.poses.size(), local->solution.poses.size());
  for (size_t n = 0; n < solved->solution.poses.size(); ++n) {
    const auto a = local->solution.poses[n].ToArray(), b = solved->solution.poses[n].ToArray();
    for (size_t c = 0; c < 6; ++c) EXPECT_NEAR(a[c], b[c], 1e-9 * std::max(1.0, std::abs(a[c]))) << n;
  }
  EXPECT_EQ(solved->e_optimised, local->e_optimised);
}

// Chunk files made without registering (cheap): the merge's checks only.
class MapChunkFiles : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = Scan("chunks_checks");
    auto scan = LoadScan(dir_);
    ASSERT_TRUE(scan.ok());
    scan_ = std::move(scan).value();
    auto g = BuildCandidatePairs(*scan_, options_);
    ASSERT_TRUE(g.ok());
    graph_ = std::move(g).value();
    for (size_t k = 0; k < ChunkCount(graph_.pairs.size(), 20); ++k) {
      const auto [b, e] = ChunkRange(k, 20, graph_.pairs.size());
      files_.push_back(dir_.parent_path() / ChunkFileName(k));
      ASSERT_TRUE(WriteFileAtomically(files_.back(), ChunkFileText(graph_, k, b, e, graph_.issues.size())).ok());
    }
  }
  std::string Merge(const std::vector<fs::path>& files) {
    auto r = MergeChunkFiles(*scan_, options_, files);
    return r.ok() ? "" : r.error().message;
  }
  fs::path dir_;
  std::optional<combwatch::Scan> scan_;
  MappingOptions options_;
  MapGraph graph_;
  std::vector<fs::path> files_;
};

TEST_F(MapChunkFiles, RefuseMissingDuplicateTruncatedAndForeignChunks) {
  const size_t candidates = testing::SmallPresetMapCandidates();
  ASSERT_EQ(graph_.pairs.size(), candidates);
  ASSERT_EQ(files_.size(), 3u) << "chunks of 20: the tests below need three";
  EXPECT_EQ(Merge(files_), "");
  EXPECT_EQ(Merge({files_[0], files_[2]}), "pairs 20..39 (of " + std::to_string(candidates) + ") are in no chunk file");
  EXPECT_NE(Merge({files_[0], files_[1], files_[1], files_[2]}).find("is also in"), std::string::npos);

  // Truncated: the last record cut off.
  std::string text = ReadText(files_[1]);
  const fs::path cut = dir_.parent_path() / "cut.edges";
  std::ofstream(cut) << text.substr(0, text.rfind("end,"));
  EXPECT_NE(Merge({files_[0], cut, files_[2]}).find("truncated: no end record"), std::string::npos);

  // A chunk of another candidate list (other options).
  MappingOptions other;
  other.inter_neighbours = 1;
  auto g = BuildCandidatePairs(*scan_, other);
  ASSERT_TRUE(g.ok());
  const fs::path foreign = dir_.parent_path() / "foreign.edges";
  ASSERT_TRUE(WriteFileAtomically(foreign, ChunkFileText(*g, 0, 0, 10, g->issues.size())).ok());
  EXPECT_NE(Merge({foreign, files_[1], files_[2]}).find("made for another candidate list"), std::string::npos);

  // A malformed number names the file and line.
  const fs::path bad = dir_.parent_path() / "bad.edges";
  std::string edited = ReadText(files_[0]);
  const size_t at = edited.find("pair,0,");
  edited.replace(edited.find(",0x", at), 3, ",zz");
  std::ofstream(bad) << edited;
  const std::string error = Merge({bad, files_[1], files_[2]});
  EXPECT_NE(error.find(bad.string() + ":4: malformed pair record"), std::string::npos) << error;

  // RunMapChunk beyond the last chunk.
  Status st = RunMapChunk(*scan_, options_, 3, 20, dir_.parent_path() / "x.edges");
  ASSERT_FALSE(st.ok());
  EXPECT_NE(st.error().message.find("chunk 3 does not exist"), std::string::npos);
}

}  // namespace
}  // namespace combwatch
