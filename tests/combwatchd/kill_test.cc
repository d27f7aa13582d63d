// Power cuts: combwatchd SIGKILLed (with everything it started) at random
// points of replayed scans, 20 times over, restarted after each. Nothing
// recorded before a kill may be lost, no half-written scan may look
// complete, the history must stay intact and no mapping job may be lost or
// finish twice.
#include <signal.h>

#include <gtest/gtest.h>

#include <fstream>
#include <map>
#include <random>
#include <set>
#include <thread>

#include "core/scan/scan.h"
#include "diagnostics/history/history.h"
#include "tests/combwatchd/daemon_support.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch {
namespace {

using namespace std::chrono_literals;

using testing::Bin;
using testing::FrameRows;

bool EndsWith(const std::string& s, const std::string& suffix) {
  return s.size() >= suffix.size() && s.compare(s.size() - suffix.size(), suffix.size(), suffix) == 0;
}

// Every scan directory of the spool: complete ones are whole, partial ones
// hold only readable frames. Returns the frames.csv rows of each directory.
std::map<std::string, std::vector<std::string>> CheckSpool(const fs::path& scans, size_t frames_per_scan) {
  std::map<std::string, std::vector<std::string>> rows;
  if (!fs::exists(scans)) return rows;
  for (const auto& e : fs::directory_iterator(scans)) {
    if (!e.is_directory()) continue;
    const std::string name = e.path().filename().string();
    auto scan = LoadScan(e.path());
    if (EndsWith(name, ".partial")) {
      // A scan cut before its first frame may have no scan.json yet; any row it lists must be readable.
      if (!scan.ok()) {
        EXPECT_TRUE(FrameRows(e.path()).empty()) << name << ": " << scan.error().message;
        continue;
      }
    } else {
      if (!scan.ok()) {
        ADD_FAILURE() << name << " looks complete but does not load: " << scan.error().message;
        continue;
      }
      EXPECT_EQ(scan->frames.size(), frames_per_scan) << name << " looks complete but is not";
      EXPECT_TRUE(scan->issues.empty()) << name << ": " << scan->issues.front().ToString();
    }
    for (size_t k = 0; k < scan->frames.size(); ++k)
      EXPECT_TRUE(LoadFrameImage(*scan, k).ok()) << name << " frame " << k;
    rows[name] = FrameRows(e.path());
  }
  return rows;
}

TEST(DaemonKill, TwentyPowerCutsLoseNothingAndRunNoJobTwice) {
  const fs::path work = testing::TempDir("daemon_kill");
  const fs::path scan = work / "kill";
  {
    const pid_t pid = testing::Spawn({Bin("combwatch"), "sim", "--preset", "small", "--seed", "51", "--scan-id",
                                      "kill", "--out", scan.string(), "-q", "--threads", "2"});
    ASSERT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  }
  const size_t frames_per_scan = FrameRows(scan).size();
  const fs::path state = work / "state";
  const fs::path runs = work / "runs.log";
  const fs::path script = work / "fake-map.sh";
  {
    std::ofstream f(script);
    f << "#!/bin/sh\n"
      << "echo \"start $2\" >> " << runs.string() << "\n"
      << "sleep 0.3\n"
      << "echo done > \"$4/report.json\"\n"
      << "echo \"end $2\" >> " << runs.string() << "\n";
  }
  fs::permissions(script, fs::perms::owner_all);
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[mapping]\nbackend = \"local\"\ncommand = \"" << script.string() << "\"\n";

  std::mt19937 rng(20261213);
  std::uniform_int_distribution<int> kill_after_ms(200, 2500);
  std::map<std::string, std::vector<std::string>> before;
  for (int round = 0; round < 20; ++round) {
    const std::vector<std::string> args = {Bin("combwatchd"), "--config", config.string(), "--state-dir",
                                           state.string(), "--metrics-bind",
                                           "127.0.0.1:" + std::to_string(testing::FreeLoopbackPort()),
                                           "--replay", scan.string(), "--replay-speed", "8"};
    testing::SpawnOptions so;
    so.output = work / "daemon.log";
    const pid_t pid = testing::Spawn(args, so);
    ASSERT_GT(pid, 0);
    std::this_thread::sleep_for(std::chrono::milliseconds(kill_after_ms(rng)));
    testing::KillGroup(pid, SIGKILL);
    testing::WaitExit(pid, 10s);

    const auto after = CheckSpool(state / "scans", frames_per_scan);
    // Nothing recorded before an earlier kill went missing or changed.
    for (const auto& [name, rows] : before) {
      auto it = after.find(name);
      ASSERT_NE(it, after.end()) << name << " disappeared after round " << round;
      ASSERT_GE(it->second.size(), rows.size()) << name;
      for (size_t r = 0; r < rows.size(); ++r) EXPECT_EQ(it->second[r], rows[r]) << name << " row " << r;
    }
    before = after;
    auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
    if (db.ok()) {
      auto integrity = (*db)->IntegrityCheck();
      ASSERT_TRUE(integrity.ok());
      EXPECT_EQ(*integrity, "ok") << "round " << round;
    }
  }

  // A last, uninterrupted run: every queued job runs to its end.
  const std::vector<std::string> args = {Bin("combwatchd"), "--config", config.string(), "--state-dir",
                                         state.string(), "--metrics-bind",
                                         "127.0.0.1:" + std::to_string(testing::FreeLoopbackPort()), "--replay",
                                         scan.string(), "--exit-after-replay", "--wait-for-mapping",
                                         "--final-scrape-seconds", "0"};
  testing::SpawnOptions so;
  so.output = work / "daemon.log";
  const pid_t pid = testing::Spawn(args, so);
  ASSERT_EQ(testing::WaitExit(pid, 180s), std::optional<int>(0)) << testing::ReadFile(work / "daemon.log");
  CheckSpool(state / "scans", frames_per_scan);

  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok()) << db.error().message;
  auto jobs = (*db)->Jobs();
  ASSERT_TRUE(jobs.ok());
  auto scans = (*db)->Scans();
  ASSERT_TRUE(scans.ok());
  size_t complete = 0;
  std::set<std::string> with_job;
  for (const auto& j : *jobs) {
    EXPECT_EQ(j.state, JobState::kDone) << j.scan_id;
    EXPECT_TRUE(with_job.insert(j.scan_id).second) << j.scan_id << " has two jobs";
  }
  for (const auto& s : *scans) {
    if (s.outcome != ScanOutcome::kComplete) continue;
    ++complete;
    EXPECT_TRUE(with_job.count(s.scan_id)) << s.scan_id << " lost its mapping job";
    EXPECT_TRUE(fs::exists(state / "maps" / s.scan_id / "report.json")) << s.scan_id;
  }
  EXPECT_GE(complete, 1u);
  // Each job committed exactly once: its output folder renamed into place
  // once ("map written to"), never again after a restart. A kill between the
  // job's own end and that commit reruns it, which is allowed; it must have
  // ended at least once.
  const std::string log = testing::ReadFile(runs);
  const std::string daemon_log = testing::ReadFile(work / "daemon.log");
  auto count = [](const std::string& text, const std::string& what) {
    size_t n = 0;
    for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
    return n;
  };
  for (const auto& s : *scans) {
    if (s.outcome != ScanOutcome::kComplete) continue;
    EXPECT_GE(count(log, "end " + s.spool_dir + "\n"), 1u) << s.scan_id << "\n" << log;
    const std::string commit = "map written to " + (state / "maps" / s.scan_id).string() + " ";
    EXPECT_LE(count(daemon_log, commit), 1u) << s.scan_id;
  }
  auto integrity = (*db)->IntegrityCheck();
  ASSERT_TRUE(integrity.ok());
  EXPECT_EQ(*integrity, "ok");
}

}  // namespace
}  // namespace combwatch
