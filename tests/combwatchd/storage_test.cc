// Disk full while recording (issue 5, storage faults): the daemon's state
// directory is a small tmpfs that the test fills in the middle of a replayed
// scan. Recording must stop cleanly with storage in ERROR and a log line
// naming ENOSPC, nothing recorded before may be damaged, the half-written scan
// must not look complete, the daemon must not die, and the next scan after
// space returns must be recorded whole.
#include <fcntl.h>
#include <signal.h>
#include <sys/mount.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <map>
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
using testing::MetricSum;

constexpr int kStatusOk = 0, kStatusError = 2;  // combwatch_component_status values

// A tmpfs mounted for the test's lifetime; unmounted (lazily, so a process
// still inside cannot keep it) on every path out of the test.
class TmpfsMount {
 public:
  TmpfsMount(const fs::path& dir, uint64_t size_bytes) : dir_(dir) {
    fs::create_directories(dir);
    const std::string options = "size=" + std::to_string(size_bytes / 1024) + "k,mode=0755";
    if (::mount("tmpfs", dir.c_str(), "tmpfs", MS_NOSUID | MS_NODEV, options.c_str()) == 0) {
      mounted_ = true;
    } else {
      error_ = std::strerror(errno);
    }
  }
  ~TmpfsMount() {
    if (mounted_) ::umount2(dir_.c_str(), MNT_DETACH);
  }
  TmpfsMount(const TmpfsMount&) = delete;
  TmpfsMount& operator=(const TmpfsMount&) = delete;
  bool mounted() const { return mounted_; }
  const std::string& error() const { return error_; }

 private:
  fs::path dir_;
  bool mounted_ = false;
  std::string error_;
};

// Kills the daemon (and what it started) if the test leaves early.
struct DaemonGuard {
  pid_t pid = -1;
  ~DaemonGuard() {
    if (pid > 0) {
      testing::KillGroup(pid, SIGKILL);
      testing::WaitExit(pid, 10s);
    }
  }
};

uint64_t ScanBytes(const fs::path& dir) {
  uint64_t total = 0;
  for (const auto& e : fs::recursive_directory_iterator(dir))
    if (e.is_regular_file()) total += (e.file_size() + 4095) / 4096 * 4096;  // tmpfs allocates pages
  return total;
}

// Writes zeros into `path` until the filesystem refuses (ENOSPC); returns the
// errno that stopped it.
int FillUntilFull(const fs::path& path) {
  const int fd = ::open(path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0600);
  if (fd < 0) return errno;
  std::vector<char> chunk(256 * 1024, 0);
  int err = 0;
  for (size_t size : {size_t(256 * 1024), size_t(4096), size_t(1)}) {
    for (;;) {
      const ssize_t w = ::write(fd, chunk.data(), size);
      if (w < 0 && errno == EINTR) continue;
      if (w < ssize_t(size)) {
        err = w < 0 ? errno : ENOSPC;
        break;
      }
    }
  }
  ::close(fd);
  return err;
}

void ExpectWholeAndReadable(const fs::path& dir, size_t frames) {
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok()) << dir << ": " << scan.error().message;
  EXPECT_EQ(scan->frames.size(), frames) << dir;
  for (const auto& issue : scan->issues) ADD_FAILURE() << dir << ": " << issue.ToString();
  for (size_t k = 0; k < scan->frames.size(); ++k) EXPECT_TRUE(LoadFrameImage(*scan, k).ok()) << dir << " frame " << k;
}

TEST(DaemonStorage, DiskFullStopsRecordingCleanlyAndRecordingResumesWhenSpaceReturns) {
  const fs::path work = testing::TempDir("daemon_enospc");
  // Three scans: "a" records with room to spare, the disk fills during "b",
  // space returns before "c".
  const std::vector<std::string> ids = {"full-a", "full-b", "full-c"};
  std::vector<fs::path> scans;
  for (size_t i = 0; i < ids.size(); ++i) {
    scans.push_back(work / ids[i]);
    ASSERT_TRUE(testing::SmallScan(scans.back(), ids[i], 81 + i));
  }
  const size_t frames_per_scan = FrameRows(scans[0]).size();
  ASSERT_GE(frames_per_scan, 12u);
  auto a = LoadScan(scans[0]);
  ASSERT_TRUE(a.ok());
  const double recorded_s = double(a->frames.back().timestamp_ns - a->frames.front().timestamp_ns) * 1e-9;
  ASSERT_GT(recorded_s, 0);

  // Room for the three scans, the history, diagnostics and the daemon's 1 MiB
  // resume probe: small enough that the test fills it in milliseconds.
  const uint64_t size_bytes = 3 * ScanBytes(scans[0]) + (6u << 20);
  const fs::path state = work / "state";
  TmpfsMount mount(state, size_bytes);
  if (!mount.mounted()) GTEST_SKIP() << "cannot mount a tmpfs at " << state << " (needs root): " << mount.error();

  // Free-space levels off, so that storage is ERROR only for the refused write.
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[health]\nstorage_free_gb_warn = 0.0\nstorage_free_gb_error = 0.0\n";
  // Paced so that one scan takes about 4 s: the test sees each phase and has
  // time to free the disk after "b" stops.
  const double speed = recorded_s / 4.0;
  const int port = testing::FreeLoopbackPort();
  std::vector<std::string> args = {Bin("combwatchd"), "--config", config.string(), "--state-dir", state.string(),
                                   "--metrics-bind", "127.0.0.1:" + std::to_string(port), "--no-mapping",
                                   "--exit-after-replay", "--final-scrape-seconds", "4", "--replay-speed",
                                   std::to_string(speed), "--replay-gap-ms", "500", "--replay"};
  for (const auto& s : scans) args.push_back(s.string());
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  DaemonGuard daemon;
  daemon.pid = testing::Spawn(args, so);
  ASSERT_GT(daemon.pid, 0);

  const fs::path filler = state / "filler";
  const fs::path partial_b = state / "scans" / "full-b.partial";
  std::vector<std::string> a_rows, b_rows_at_fill;
  std::string exposition_full, exposition_last, exposition_final;
  enum class Phase { kWaitForB, kWaitForError, kWaitForExit } phase = Phase::kWaitForB;
  std::optional<int> exit_code;
  const auto deadline = std::chrono::steady_clock::now() + 120s;
  while (!exit_code && std::chrono::steady_clock::now() < deadline) {
    exit_code = testing::WaitExit(daemon.pid, 10ms);
    if (exit_code) break;
    if (phase == Phase::kWaitForExit && exposition_final.empty() &&
        testing::ReadFile(work / "combwatchd.log").find("replay finished") != std::string::npos) {
      // Health is published just before that line. On a loaded machine (under
      // ASan, beside a CPU-heavy test) every 500 ms scrape can time out, so
      // the final values get one scrape with 3 s to answer, inside the 4 s window.
      if (auto m = testing::Scrape(port, 3000)) exposition_final = *m;
      continue;
    }
    if (auto m = testing::Scrape(port, 500)) exposition_last = *m;
    if (phase == Phase::kWaitForB && fs::is_directory(state / "scans" / "full-a") &&
        FrameRows(partial_b).size() >= 6) {
      a_rows = FrameRows(state / "scans" / "full-a");
      ASSERT_EQ(FillUntilFull(filler), ENOSPC);
      b_rows_at_fill = FrameRows(partial_b);
      phase = Phase::kWaitForError;
    } else if (phase == Phase::kWaitForError &&
               testing::ReadFile(work / "combwatchd.log").find("(ENOSPC)") != std::string::npos) {
      // Storage reports the refused write (health is published every 0.5 s).
      for (int i = 0; i < 40; ++i) {
        auto m = testing::Scrape(port, 500);
        if (m && MetricSum(*m, "combwatch_component_status", "component=\"storage\"") == kStatusError) {
          exposition_full = *m;
          break;
        }
        std::this_thread::sleep_for(50ms);
      }
      ASSERT_FALSE(exposition_full.empty()) << "storage never went to ERROR\n" << exposition_last;
      fs::remove(filler);  // space returns
      phase = Phase::kWaitForExit;
    }
  }
  ASSERT_TRUE(exit_code) << "combwatchd did not finish\n" << testing::ReadFile(work / "combwatchd.log");
  daemon.pid = -1;
  const std::string log = testing::ReadFile(work / "combwatchd.log");
  ASSERT_EQ(phase, Phase::kWaitForExit) << "the test never reached the full disk\n" << log;
  EXPECT_EQ(*exit_code, 0) << log;  // the daemon did not die

  // The log names the cause and the consequence, then the recovery.
  EXPECT_NE(log.find("No space left on device (ENOSPC); recording stops until the disk accepts writes again"),
            std::string::npos) << log;
  EXPECT_NE(log.find("recording resumes"), std::string::npos) << log;

  // "a", recorded before the disk filled, is untouched.
  ExpectWholeAndReadable(state / "scans" / "full-a", frames_per_scan);
  EXPECT_EQ(FrameRows(state / "scans" / "full-a"), a_rows);
  // "b" stays .partial: every row written before the disk filled is still
  // there and readable, no partial row, no temporary file, never complete.
  EXPECT_FALSE(fs::exists(state / "scans" / "full-b"));
  {
    const auto rows = FrameRows(partial_b);
    ASSERT_GE(rows.size(), b_rows_at_fill.size());
    EXPECT_LT(rows.size(), frames_per_scan);
    for (size_t r = 0; r < b_rows_at_fill.size(); ++r) EXPECT_EQ(rows[r], b_rows_at_fill[r]);
    ExpectWholeAndReadable(partial_b, rows.size());
    for (const auto& e : fs::recursive_directory_iterator(partial_b))
      EXPECT_NE(e.path().extension(), ".tmp") << e.path() << " left behind by a refused write";
  }
  // "c", after space returned, is recorded whole and diagnosed.
  ExpectWholeAndReadable(state / "scans" / "full-c", frames_per_scan);
  EXPECT_TRUE(fs::exists(state / "diagnostics" / "full-c" / "diagnostics.json"));

  // Metrics: two complete scans, one interrupted; storage back to OK.
  ASSERT_FALSE(exposition_final.empty()) << "no scrape answered in the final window\n" << log;
  exposition_last = exposition_final;
  EXPECT_EQ(MetricSum(exposition_last, "combwatch_scans_total", "outcome=\"complete\""), 2.0) << exposition_last;
  EXPECT_EQ(MetricSum(exposition_last, "combwatch_scans_total", "outcome=\"interrupted\""), 1.0) << exposition_last;
  EXPECT_EQ(MetricSum(exposition_last, "combwatch_component_status", "component=\"storage\""), kStatusOk)
      << exposition_last;

  // The history took every scan (b's row once the disk had room again) and is intact.
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok()) << db.error().message;
  auto rows = (*db)->Scans();
  ASSERT_TRUE(rows.ok());
  std::map<std::string, ScanOutcome> outcomes;
  for (const auto& r : *rows) outcomes[r.scan_id] = r.outcome;
  EXPECT_EQ(outcomes.size(), 3u);
  EXPECT_EQ(outcomes["full-a"], ScanOutcome::kComplete);
  EXPECT_EQ(outcomes["full-b"], ScanOutcome::kInterrupted);
  EXPECT_EQ(outcomes["full-c"], ScanOutcome::kComplete);
  auto integrity = (*db)->IntegrityCheck();
  ASSERT_TRUE(integrity.ok());
  EXPECT_EQ(*integrity, "ok");
}

}  // namespace
}  // namespace combwatch
