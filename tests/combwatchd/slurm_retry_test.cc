// combwatchd with mapping.backend = "slurm" when no controller answers: an
// sbatch stand-in first on PATH fails as the real one does when slurmctld is
// unreachable. The scan's job stays queued (pending, no attempt spent, the
// reason kept, retried with backoff), the queue depth says so, nothing is
// counted as failed, and the job is still there after a restart. Needs no
// Slurm installation (tests/slurm has the real cluster).
#include <signal.h>

#include <cstdlib>
#include <fstream>
#include <regex>
#include <thread>

#include <gtest/gtest.h>

#include "diagnostics/history/history.h"
#include "tests/support/http_client.h"
#include "tests/support/process.h"
#include "core/mapping/map_chunks.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;
using namespace std::chrono_literals;
using testing::BinaryPath;
using testing::ReadFile;

TEST(DaemonSlurm, UnreachableControllerKeepsTheScanQueuedAndRetries) {
  const fs::path work = testing::TempDir("daemon_slurm_retry");
  const fs::path scan = work / "scans" / "retryscan";
  {
    const pid_t pid = testing::Spawn({BinaryPath("combwatch").string(), "sim", "--preset", "small", "--scan-id",
                                      "retryscan", "--out", scan.string(), "-q", "--threads", "2"});
    ASSERT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  }
  const fs::path bin = work / "bin";
  fs::create_directories(bin);
  {
    std::ofstream f(bin / "sbatch");
    f << "#!/bin/sh\necho \"$@\" >> " << (work / "sbatch.calls").string() << "\n"
      << "echo 'sbatch: error: Batch job submission failed: Unable to contact slurm controller (connect failure)' >&2\n"
      << "exit 1\n";
  }
  fs::permissions(bin / "sbatch", fs::perms::owner_all);
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[mapping]\nbackend = \"slurm\"\npartition = \"bees\"\nchunk = 16\npoll_seconds = 0.2\n"
                        << "submit_retry_seconds = 0.2\nsbatch_args = [\"--account=hive\"]\n";
  const fs::path state = work / "state";
  std::map<std::string, std::string> env;
  env["PATH"] = bin.string() + ":" + std::string(std::getenv("PATH") ? std::getenv("PATH") : "/usr/bin:/bin");
  env["SLURM_CONF"] = (work / "no-such-slurm.conf").string();
  auto args = [&](int port) {
    return std::vector<std::string>{BinaryPath("combwatchd").string(), "--config", config.string(), "--state-dir",
                                    state.string(), "--metrics-bind", "127.0.0.1:" + std::to_string(port),
                                    "--log-level", "debug", "--replay", scan.string()};
  };
  int port = testing::FreeLoopbackPort();
  pid_t daemon = testing::Spawn(args(port), {env, work / "first.log", false});
  ASSERT_GT(daemon, 0);

  std::optional<MappingJob> job;
  for (auto deadline = std::chrono::steady_clock::now() + 120s; std::chrono::steady_clock::now() < deadline;) {
    auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
    if (db.ok()) {
      auto j = (*db)->JobOf("retryscan");
      if (j.ok() && *j && (*j)->submit_failures >= 3) {
        job = *j;
        break;
      }
    }
    std::this_thread::sleep_for(100ms);
  }
  ASSERT_TRUE(job) << ReadFile(work / "first.log");
  EXPECT_NE(job->state, JobState::kFailed);
  EXPECT_NE(job->state, JobState::kDone);
  EXPECT_LE(job->attempts, 1);
  EXPECT_NE(job->error.find("Unable to contact slurm controller"), std::string::npos) << job->error;
  // Every try passed the configured partition and sbatch arguments.
  const std::string calls = ReadFile(work / "sbatch.calls");
  EXPECT_NE(calls.find("--partition=bees"), std::string::npos) << calls;
  EXPECT_NE(calls.find("--account=hive"), std::string::npos) << calls;
  const size_t chunks = ChunkCount(testing::SmallPresetMapCandidates(), 16);
  EXPECT_NE(calls.find("--array=0-" + std::to_string(chunks - 1)), std::string::npos) << calls;
  // The queue still holds it; nothing counted as failed.
  auto r = testing::HttpRequest("127.0.0.1", port, "GET", "/metrics");
  ASSERT_TRUE(r.ok());
  EXPECT_TRUE(std::regex_search(r->body, std::regex(R"(combwatch_mapping_queue_depth(\{[^}]*\})? 1(\.0)?\n)"))) << r->body;
  EXPECT_FALSE(std::regex_search(r->body, std::regex(R"(combwatch_mapping_jobs_total\{[^}]*outcome="failed"[^}]*\} [1-9])")))
      << r->body;
  EXPECT_NE(ReadFile(work / "first.log").find("the scan stays queued"), std::string::npos);

  testing::KillGroup(daemon, SIGTERM);
  EXPECT_EQ(testing::WaitExit(daemon, 30s), std::optional<int>(0)) << ReadFile(work / "first.log");
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok());
  auto after = (*db)->JobOf("retryscan");
  ASSERT_TRUE(after.ok() && *after);
  EXPECT_EQ((*after)->state, JobState::kPending);  // parked, not lost
  EXPECT_GE((*after)->submit_failures, 3);
}

}  // namespace
}  // namespace combwatch
