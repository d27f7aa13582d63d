// `combwatch map --backend slurm` on a real single-node Slurm cluster brought
// up for each test (tests/support/slurm_cluster.h), against the local
// backend on the same scan: edges.csv identical, poses equal to 1e-9
// relative. Skips when munged or the Slurm daemons are not installed.
#include <cmath>
#include <sstream>
#include <thread>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "sim/sim.h"
#include "tests/support/process.h"
#include "tests/support/slurm_cluster.h"
#include "core/mapping/map_chunks.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;
using testing::BinaryPath;
using testing::ReadFile;

// Runs the combwatch binary with SLURM_CONF set; exit status, output in *out.
int Combwatch(const testing::LocalSlurm& slurm, const std::vector<std::string>& args, std::string* out,
              std::chrono::seconds timeout = std::chrono::seconds(120)) {
  static int run = 0;
  const fs::path log = testing::TempDir("slurm_cli_" + std::to_string(::getpid()) + "_" + std::to_string(++run)) / "out.log";
  std::vector<std::string> argv = {BinaryPath("combwatch").string()};
  argv.insert(argv.end(), args.begin(), args.end());
  const pid_t pid = testing::Spawn(argv, {slurm.Env(), log, false});
  auto status = testing::WaitExit(pid, timeout);
  if (!status) {
    testing::KillGroup(pid, SIGKILL);
    (void)testing::WaitExit(pid, std::chrono::seconds(5));
  }
  *out = ReadFile(log);
  return status ? *status : -1;
}

std::vector<std::vector<std::string>> Csv(const fs::path& path) {
  std::vector<std::vector<std::string>> rows;
  std::istringstream in(ReadFile(path));
  std::string line;
  while (std::getline(in, line)) {
    std::vector<std::string> fields;
    std::stringstream s(line);
    std::string f;
    while (std::getline(s, f, ',')) fields.push_back(f);
    rows.push_back(fields);
  }
  return rows;
}

// edges.csv identical; poses.csv equal to 1e-9 relative (1e-9 absolute near 0).
void ExpectSameMap(const fs::path& local, const fs::path& slurm) {
  EXPECT_EQ(ReadFile(local / "edges.csv"), ReadFile(slurm / "edges.csv"));
  const auto a = Csv(local / "poses.csv"), b = Csv(slurm / "poses.csv");
  ASSERT_EQ(a.size(), b.size());
  ASSERT_GT(a.size(), 1u);
  for (size_t r = 1; r < a.size(); ++r) {
    ASSERT_EQ(a[r].size(), b[r].size());
    EXPECT_EQ(a[r][0], b[r][0]);
    for (size_t c = 1; c < a[r].size(); ++c) {
      const double x = std::stod(a[r][c]), y = std::stod(b[r][c]);
      EXPECT_LE(std::abs(x - y), 1e-9 * std::max(1.0, std::abs(x))) << "pose row " << r << " column " << c;
    }
  }
  const auto ra = nlohmann::json::parse(ReadFile(local / "report.json"));
  const auto rb = nlohmann::json::parse(ReadFile(slurm / "report.json"));
  EXPECT_EQ(ra["edges"], rb["edges"]);
  EXPECT_EQ(ra["consistency"], rb["consistency"]);
}

class SlurmMap : public ::testing::Test {
 protected:
  void SetUp() override {
    if (auto missing = testing::LocalSlurm::Missing()) GTEST_SKIP() << *missing;
    const std::string error = slurm_.Start(2);
    ASSERT_EQ(error, "");
    dir_ = testing::TempDir("slurm_map_" + std::string(::testing::UnitTest::GetInstance()->current_test_info()->name()));
    scan_ = dir_ / "scan";
    auto o = sim::SimOptions::Preset("small");
    ASSERT_TRUE(o.ok());
    Status st = sim::WriteSimScan(*o, scan_, 2);
    ASSERT_TRUE(st.ok()) << st.error().message;
    std::string out;
    ASSERT_EQ(Combwatch(slurm_, {"map", scan_.string(), "--out", (dir_ / "local").string(), "--no-mosaic", "-q",
                                 "--threads", "2"},
                        &out),
              0)
        << out;
  }

  std::vector<std::string> MapArgs(const std::string& out, size_t chunk) const {
    return {"map", scan_.string(), "--out", (dir_ / out).string(), "--no-mosaic", "--backend", "slurm",
            "--chunk", std::to_string(chunk), "--poll", "0.2"};
  }

  testing::LocalSlurm slurm_;
  fs::path dir_, scan_;
};

TEST_F(SlurmMap, MatchesTheLocalBackend) {
  std::vector<std::string> args = MapArgs("slurm", 16);
  args.push_back("--wait");
  std::string out;
  ASSERT_EQ(Combwatch(slurm_, args, &out), 0) << out;
  EXPECT_NE(out.find("submitted: array "), std::string::npos) << out;
  const std::string chunks = std::to_string(ChunkCount(testing::SmallPresetMapCandidates(), 16));
  EXPECT_NE(out.find("done: chunks " + chunks + "/" + chunks + " done; merge done"), std::string::npos) << out;
  ASSERT_TRUE(fs::exists(dir_ / "slurm" / "report.json"));
  EXPECT_FALSE(fs::exists(dir_ / "slurm.partial"));
  ExpectSameMap(dir_ / "local", dir_ / "slurm");

  // jobs: done; a re-run of a finished map submits nothing.
  ASSERT_EQ(Combwatch(slurm_, {"jobs", (dir_ / "slurm").string(), "--json"}, &out), 0) << out;
  EXPECT_EQ(nlohmann::json::parse(out)["state"], "done") << out;
  ASSERT_EQ(Combwatch(slurm_, MapArgs("slurm", 16), &out), 0) << out;
  EXPECT_NE(out.find("already mapped"), std::string::npos) << out;
}

TEST_F(SlurmMap, KilledChunkIsResubmittedAndTheMapIsStillIdentical) {
  // A small scan's pairs in chunks of 14: 4 tasks, two at a time on the 2-CPU node.
  ASSERT_EQ(ChunkCount(testing::SmallPresetMapCandidates(), 14), 4u);
  // Task 1 is cancelled once squeue shows it running (it registers for
  // about a second). On a loaded machine the cancel can land after the task
  // has written its chunk: then nothing was killed, and the map starts over
  // (at most three times).
  std::string out;
  const fs::path work = dir_ / "slurm.partial";
  nlohmann::json state;
  bool killed_mid_run = false;
  for (int attempt = 0; attempt < 3 && !killed_mid_run; ++attempt) {
    if (attempt > 0) {
      slurm_.Run("scancel --user=root");
      fs::remove_all(work);
      fs::remove_all(dir_ / "slurm");
    }
    ASSERT_EQ(Combwatch(slurm_, MapArgs("slurm", 14), &out), 0) << out;
    const auto spool = nlohmann::json::parse(ReadFile(work / "slurm" / "job.json"));
    const std::string array = spool["submissions"][0]["array_id"];
    bool cancelled = false;
    for (int k = 0; k < 300 && !cancelled; ++k) {
      if (slurm_.Run("squeue -h -r -o '%i %T' -j " + array).find(array + "_1 RUNNING") != std::string::npos) {
        slurm_.Run("scancel " + array + "_1");
        cancelled = true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    ASSERT_TRUE(cancelled) << "task 1 never ran: " << slurm_.Run("squeue -r");
    // The other tasks finish, the merge is cancelled (its dependency can
    // never be met) and chunk 1 has no edge file; or all four finished.
    for (int k = 0; k < 300; ++k) {
      ASSERT_NE(Combwatch(slurm_, {"jobs", (dir_ / "slurm").string(), "--json"}, &out), -1);
      state = nlohmann::json::parse(out);
      if (state["chunks_done"] == 3 && state["merge"] == "failed") break;
      if (state["chunks_done"] == 4 || state["state"] == "done") break;
      std::this_thread::sleep_for(std::chrono::milliseconds(200));
    }
    killed_mid_run = state["chunks_done"] == 3;
  }
  ASSERT_TRUE(killed_mid_run) << "the cancel of task 1 came after it finished, three times: " << out;
  EXPECT_EQ(state["state"], "failed") << out;
  EXPECT_EQ(state["chunks_failed"], nlohmann::json::array({1})) << out;
  EXPECT_FALSE(fs::exists(work / "slurm" / "edges" / "chunk-000001.edges"));
  // Every file under a chunk's name is whole (a task writes a temporary name and renames it).
  for (const auto& e : fs::directory_iterator(work / "slurm" / "edges")) {
    if (e.path().extension() != ".edges") continue;
    const std::string text = ReadFile(e.path());
    EXPECT_NE(text.find("\nend,"), std::string::npos) << "half-written: " << e.path();
  }
  EXPECT_EQ(Combwatch(slurm_, {"jobs", (dir_ / "slurm").string()}, &out), 1) << out;
  EXPECT_NE(out.find("failed: chunks 3/4 done, 1 failed (1)"), std::string::npos) << out;

  // Other options than the stored ones are refused, naming the difference.
  EXPECT_EQ(Combwatch(slurm_, MapArgs("slurm", 4), &out), 1) << out;
  EXPECT_NE(out.find("chunk (was 14, now 4)"), std::string::npos) << out;
  std::vector<std::string> other = MapArgs("slurm", 14);
  other.push_back("--inter-neighbours=3");
  EXPECT_EQ(Combwatch(slurm_, other, &out), 1) << out;
  EXPECT_NE(out.find("inter_neighbours (was 2, now 3)"), std::string::npos) << out;

  // The same command again submits chunk 1 alone and commits the map.
  std::vector<std::string> again = MapArgs("slurm", 14);
  again.push_back("--wait");
  ASSERT_EQ(Combwatch(slurm_, again, &out), 0) << out;
  EXPECT_NE(out.find("(1 of 4 chunks; 3 already done)"), std::string::npos) << out;
  const auto final_spool = nlohmann::json::parse(ReadFile(dir_ / "slurm" / "slurm" / "job.json"));
  ASSERT_EQ(final_spool["submissions"].size(), 2u);
  EXPECT_EQ(final_spool["submissions"][1]["chunks"], nlohmann::json::array({1}));
  ExpectSameMap(dir_ / "local", dir_ / "slurm");
}

}  // namespace
}  // namespace combwatch
