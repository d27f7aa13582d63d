// combwatchd with mapping.backend = "slurm" against a real localhost Slurm
// (tests/support/slurm_cluster.h): while sbatch cannot reach the controller
// (a stand-in sbatch first on PATH fails as the real one does) the scan stays
// queued and the submission is retried without spending attempts; then the
// job array and the merge run, the history keeps their job ids, and the
// metrics count the job done with an empty queue.
#include <signal.h>

#include <cstdlib>
#include <fstream>
#include <regex>
#include <thread>
#include <tuple>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "diagnostics/history/history.h"
#include "tests/support/fused_map.h"
#include "tests/support/http_client.h"
#include "tests/support/process.h"
#include "tests/support/slurm_cluster.h"
#include "core/mapping/map_chunks.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using testing::BinaryPath;
using testing::ReadFile;

std::optional<MappingJob> JobOf(const fs::path& db_path, const std::string& scan_id) {
  auto db = HistoryDb::Open(db_path, {.read_only = true});
  if (!db.ok()) return std::nullopt;
  auto job = (*db)->JobOf(scan_id);
  return job.ok() ? *job : std::nullopt;
}

TEST(SlurmDaemon, RetriesWhileTheControllerIsAwayThenMapsAndRecordsTheJobIds) {
  if (auto missing = testing::LocalSlurm::Missing()) GTEST_SKIP() << *missing;
  testing::LocalSlurm slurm;
  ASSERT_EQ(slurm.Start(2), "");
  const fs::path work = testing::TempDir("slurm_daemon");
  const fs::path scan = work / "scans" / "slurmscan";
  {
    const pid_t pid = testing::Spawn({BinaryPath("combwatch").string(), "sim", "--preset", "small", "--scan-id",
                                      "slurmscan", "--out", scan.string(), "-q", "--threads", "2"});
    ASSERT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  }
  // sbatch that cannot reach the controller while `away` exists.
  const fs::path bin = work / "bin", away = work / "away";
  fs::create_directories(bin);
  {
    std::ofstream f(bin / "sbatch");
    f << "#!/bin/sh\n"
      << "if [ -e " << away.string() << " ]; then\n"
      << "  echo 'sbatch: error: Batch job submission failed: Unable to contact slurm controller (connect failure)' >&2\n"
      << "  exit 1\nfi\n"
      << "exec " << testing::FindProgram("sbatch") << " \"$@\"\n";
  }
  fs::permissions(bin / "sbatch", fs::perms::owner_all);
  std::ofstream(away) << "1";

  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[mapping]\nbackend = \"slurm\"\nchunk = 16\npoll_seconds = 0.3\n"
                        << "submit_retry_seconds = 0.3\nextra_args = [\"--no-mosaic\"]\n";
  const fs::path state = work / "state";
  const int port = testing::FreeLoopbackPort();
  std::map<std::string, std::string> env = slurm.Env();
  env["PATH"] = bin.string() + ":" + std::string(std::getenv("PATH") ? std::getenv("PATH") : "/usr/bin:/bin");
  const pid_t daemon = testing::Spawn(
      {BinaryPath("combwatchd").string(), "--config", config.string(), "--state-dir", state.string(), "--metrics-bind",
       "127.0.0.1:" + std::to_string(port), "--log-level", "debug", "--replay", scan.string(), "--exit-after-replay",
       "--wait-for-mapping", "--final-scrape-seconds", "60"},
      {env, work / "combwatchd.log", false});
  ASSERT_GT(daemon, 0);
  struct Stopper {
    pid_t pid;
    ~Stopper() {
      testing::KillGroup(pid, SIGKILL);
      (void)testing::WaitExit(pid, 10s);
    }
  } stopper{daemon};

  // Deferred, not failed: pending, no attempt spent, the reason kept.
  std::optional<MappingJob> job;
  for (auto deadline = std::chrono::steady_clock::now() + 120s; std::chrono::steady_clock::now() < deadline;) {
    job = JobOf(state / "history.db", "slurmscan");
    if (job && job->submit_failures >= 3) break;
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(job && job->submit_failures >= 3) << ReadFile(work / "combwatchd.log");
  EXPECT_EQ(job->state == JobState::kFailed, false);
  EXPECT_LE(job->attempts, 1);  // 0 while pending; 1 while a retry is being submitted
  EXPECT_NE(job->error.find("Unable to contact slurm controller"), std::string::npos) << job->error;
  EXPECT_EQ(job->external_id, "");

  // The controller is back: the job array and the merge run; the daemon sees the commit.
  fs::remove(away);
  std::string metrics;
  const std::regex done_line(R"(combwatch_mapping_jobs_total\{[^}]*outcome="done"[^}]*\} 1(\.0)?\n)");
  const std::regex depth_zero(R"(combwatch_mapping_queue_depth(\{[^}]*\})? 0(\.0)?\n)");
  for (auto deadline = std::chrono::steady_clock::now() + 120s; std::chrono::steady_clock::now() < deadline;) {
    auto r = testing::HttpRequest("127.0.0.1", port, "GET", "/metrics");
    if (r.ok()) metrics = r->body;
    if (std::regex_search(metrics, done_line) && std::regex_search(metrics, depth_zero)) break;
    std::this_thread::sleep_for(200ms);
  }
  EXPECT_TRUE(std::regex_search(metrics, done_line)) << metrics << ReadFile(work / "combwatchd.log");
  EXPECT_TRUE(std::regex_search(metrics, depth_zero)) << metrics;
  EXPECT_TRUE(fs::exists(state / "maps" / "slurmscan" / "report.json")) << ReadFile(work / "combwatchd.log");
  EXPECT_FALSE(fs::exists(state / "maps" / "slurmscan.partial"));

  job = JobOf(state / "history.db", "slurmscan");
  ASSERT_TRUE(job);
  EXPECT_EQ(job->state, JobState::kDone) << job->error;
  EXPECT_EQ(job->attempts, 1);
  EXPECT_TRUE(std::regex_match(job->external_id, std::regex("array [0-9]+, merge [0-9]+"))) << job->external_id;
  EXPECT_NE(job->external_state.find("done"), std::string::npos) << job->external_state;
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok());
  auto subs = (*db)->SubmissionsOf(job->id);
  ASSERT_TRUE(subs.ok());
  ASSERT_EQ(subs->size(), 1u);
  EXPECT_EQ(size_t((*subs)[0].chunks), ChunkCount(testing::SmallPresetMapCandidates(), 16));
  EXPECT_EQ("array " + (*subs)[0].array_id + ", merge " + (*subs)[0].merge_id, job->external_id);

  // `combwatch history --json` shows them too.
  const fs::path history_out = work / "history.json";
  const pid_t pid = testing::Spawn({BinaryPath("combwatch").string(), "history", "--db", (state / "history.db").string(),
                                    "--json"},
                                   {{}, history_out, false});
  ASSERT_EQ(testing::WaitExit(pid, 30s), std::optional<int>(0));
  const auto rows = nlohmann::json::parse(ReadFile(history_out));
  ASSERT_EQ(rows.size(), 1u);
  EXPECT_EQ(rows[0]["mapping"], "done");
  EXPECT_EQ(rows[0]["mapping_job"]["external_id"], job->external_id);
  EXPECT_EQ(rows[0]["mapping_job"]["backend"], "slurm");
}

// mapping.fuse_last with the Slurm backend: the cluster maps both scans of
// one comb (the comb 1.2 mm elsewhere the second time), and after the second
// map is committed the daemon fuses the two maps here, at idle priority,
// into maps/fused-ROBOT-SIDE, the newest map the reference; the second
// scan's report then links the fused map.
TEST(SlurmDaemon, FusesTheLastMapsOfOneCombOnceTheClusterHasMappedThem) {
  if (auto missing = testing::LocalSlurm::Missing()) GTEST_SKIP() << *missing;
  testing::LocalSlurm slurm;
  ASSERT_EQ(slurm.Start(2), "");
  const fs::path work = testing::TempDir("slurm_daemon_fuse");
  std::vector<fs::path> scans;
  for (const auto& [name, seed, offset] : {std::tuple<const char*, int, const char*>{"sfuse1", 61, "0"},
                                          std::tuple<const char*, int, const char*>{"sfuse2", 62, "1.2"}}) {
    scans.push_back(work / "scans" / name);
    const pid_t pid = testing::Spawn({BinaryPath("combwatch").string(), "sim", "--preset", "small", "--seed",
                                      std::to_string(seed), "--scan-id", name, "--comb-seed", "9", "--comb-offset-mm",
                                      offset, "-0.4", "--out", scans.back().string(), "-q", "--threads", "2"});
    ASSERT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  }
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[mapping]\nbackend = \"slurm\"\nchunk = 32\npoll_seconds = 0.3\nfuse_last = 2\n";
  const fs::path state = work / "state";
  std::vector<std::string> args = {BinaryPath("combwatchd").string(), "--config", config.string(), "--state-dir",
                                   state.string(), "--metrics-bind", "127.0.0.1:" + std::to_string(testing::FreeLoopbackPort()),
                                   "--exit-after-replay", "--wait-for-mapping", "--final-scrape-seconds", "0", "--replay"};
  for (const auto& scan : scans) args.push_back(scan.string());
  const pid_t daemon = testing::Spawn(args, {slurm.Env(), work / "combwatchd.log", false});
  ASSERT_GT(daemon, 0);
  const std::optional<int> exit = testing::WaitExit(daemon, 300s);
  if (!exit) testing::KillGroup(daemon, SIGKILL);
  const std::string log = ReadFile(work / "combwatchd.log");
  ASSERT_EQ(exit, std::optional<int>(0)) << log;
  // The first scan's comb lies 1.2 mm (30 px) further left: +30 px into the second's world.
  const std::optional<fs::path> fused = testing::ExpectFusedMapOfTwo(state, "sfuse2", 30, log);
  ASSERT_TRUE(fused);
  const std::string page = ReadFile(state / "diagnostics/sfuse2/index.html");
  EXPECT_NE(page.find("\"fused\":\"/maps/" + fused->filename().string() + "/\""), std::string::npos) << log;
}

}  // namespace
}  // namespace combwatch
