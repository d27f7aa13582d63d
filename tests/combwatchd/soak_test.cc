// Soak (issue 5): sim scans replayed back to back through combwatchd as fast
// as it goes, with the process sampled in the idle gap after each scan
// (--replay-gap-ms): resident memory, open file descriptors and threads must
// stay flat, and every scan must have its metrics and its history row.
//
// "Flat": after WARM-UP scans, the last WINDOW scans against the first
// WINDOW ones: fds and threads exactly equal in every sample, peak RSS within
// max(16 MiB, 10 %). RSS is a high-water mark of the heap: it rises in rare
// steps of 3-7 MiB (e.g. when the finisher still holds one scan's buffers as
// the recorder fills the next; glibc keeps the pages), then stays; in five
// 50-scan runs on a loaded 2-core machine the windows differed by 1.5-11.5 MiB
// (first window 148-159 MiB). The bound catches a leak above ~0.55 MiB per
// scan (16 MiB over the 30 scans between the windows): two 640x360 16-bit
// frames per scan, not one. The final scan is left out of the windows: the
// replay has ended by then, and the acquisition thread with it.
// A sample counts only if the daemon is idle around it, on scrapes before and
// after: combwatch_scan_in_progress 0 and combwatch_scans_total equal to the
// scans started so far (the log's "scan started" lines), i.e. the finisher
// is done too. A scan that ends while the finisher still concludes the one
// before has no idle moment and no sample (shown as "-"); a window needs
// kMinSamples of its kWindow scans.
// COMBWATCH_SOAK_SCANS overrides the number of scans (default 50, at least
// 2 x WINDOW + WARM-UP + 1); bench/soak.sh runs this test and keeps its table.
#include <signal.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <set>
#include <thread>

#include "diagnostics/history/history.h"
#include "tests/combwatchd/daemon_support.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch {
namespace {

using namespace std::chrono_literals;
using testing::Bin;
using testing::MetricSum;

constexpr size_t kWarmUp = 10, kWindow = 10, kMinSamples = 6;

// Sanitizer builds run the same 50 scans (for the sanitizers' reports) and
// check every scan's metrics and history row, but not the flatness: RSS there
// is ASan's quarantine and shadow memory, and the instrumented finisher runs
// longer than the replay gap (in the first ASan runs, with 500 ms and then
// 3 s gaps, at most 2 of 50 scans had an idle moment to sample). The normal
// build, CI's first step, measures the flatness.
//
// The daemon's time budget for the 50 scans: under ThreadSanitizer on 2
// shared cores they took over 600 s (about 10 s a scan).
#if defined(__SANITIZE_ADDRESS__) || defined(__SANITIZE_THREAD__)
constexpr bool kCheckFlatness = false;
constexpr std::chrono::seconds kBudget{1500};
#else
constexpr bool kCheckFlatness = true;
constexpr std::chrono::seconds kBudget{600};
#endif

struct ProcessSample {
  int64_t rss_kb = 0;
  int64_t fds = 0;
  int64_t threads = 0;
};

std::optional<ProcessSample> SampleOnce(pid_t pid) {
  const fs::path proc = "/proc/" + std::to_string(pid);
  std::ifstream status(proc / "status");
  if (!status) return std::nullopt;
  ProcessSample s;
  std::string key;
  while (status >> key) {
    if (key == "VmRSS:") status >> s.rss_kb;
    else if (key == "Threads:") status >> s.threads;
    status.ignore(1 << 20, '\n');
  }
  std::error_code ec;
  for (auto it = fs::directory_iterator(proc / "fd", ec); !ec && it != fs::directory_iterator(); it.increment(ec))
    ++s.fds;
  if (ec) return std::nullopt;
  return s;
}

// Rows in the daemon's history (0 while it cannot be read).
size_t HistoryRows(const fs::path& db_path) {
  auto db = HistoryDb::Open(db_path, {.read_only = true});
  if (!db.ok()) return 0;
  auto rows = (*db)->Scans();
  return rows.ok() ? rows->size() : 0;
}

// Three samples 20 ms apart: the fewest fds and threads (a scrape's socket or
// a retention walk's directory fd may be open for a moment; a leak stays),
// the last RSS.
std::optional<ProcessSample> Sample(pid_t pid) {
  std::optional<ProcessSample> best;
  for (int i = 0; i < 3; ++i) {
    if (i) std::this_thread::sleep_for(20ms);
    auto s = SampleOnce(pid);
    if (!s) return std::nullopt;
    if (!best) best = s;
    best->fds = std::min(best->fds, s->fds);
    best->threads = std::min(best->threads, s->threads);
    best->rss_kb = s->rss_kb;
  }
  return best;
}

size_t Occurrences(const std::string& text, const std::string& what) {
  size_t n = 0;
  for (size_t p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

size_t SoakScans() {
  const char* env = std::getenv("COMBWATCH_SOAK_SCANS");
  if (!env) return 50;
  const long n = std::strtol(env, nullptr, 10);
  return n >= long(2 * kWindow + kWarmUp + 1) ? size_t(n) : 0;
}

TEST(DaemonSoak, FiftyScansBackToBackKeepMemoryFdsAndThreadsFlat) {
  const size_t total = SoakScans();
  ASSERT_GT(total, 0u) << "COMBWATCH_SOAK_SCANS must be at least " << 2 * kWindow + kWarmUp + 1;
  const fs::path work = testing::TempDir("daemon_soak");
  // Three different scans, replayed in turn; the daemon gives a repeated scan
  // id a numeric suffix (soak-0, soak-0-1, ...), so each replay is its own scan.
  std::vector<fs::path> distinct;
  for (int i = 0; i < 3; ++i) {
    distinct.push_back(work / ("soak-" + std::to_string(i)));
    ASSERT_TRUE(testing::SmallScan(distinct.back(), "soak-" + std::to_string(i), 91 + i));
  }
  const size_t frames_per_scan = testing::FrameRows(distinct[0]).size();
  // No retention: a removed spool directory would free its id for reuse.
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[retention]\nkeep_scans = 0\nmax_gb = 0.0\n";
  const fs::path state = work / "state";
  const int port = testing::FreeLoopbackPort();
  std::vector<std::string> args = {Bin("combwatchd"), "--config", config.string(), "--state-dir", state.string(),
                                   "--metrics-bind", "127.0.0.1:" + std::to_string(port), "--no-mapping",
                                   "--exit-after-replay", "--final-scrape-seconds", "1",
                                   "--replay-gap-ms", "500", "--replay"};
  for (size_t k = 0; k < total; ++k) args.push_back(distinct[k % distinct.size()].string());
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  const pid_t pid = testing::Spawn(args, so);
  ASSERT_GT(pid, 0);

  // After each scan ends (combwatch_scans_total goes up) the daemon is idle
  // for the 500 ms gap: sample it there.
  std::vector<std::optional<ProcessSample>> samples(total + 1);
  std::string exposition;
  const auto t0 = std::chrono::steady_clock::now();
  std::optional<int> exit_code;
  std::printf("%5s %9s %5s %8s %9s\n", "scan", "rss_kib", "fds", "threads", "elapsed_s");
  while (!exit_code && std::chrono::steady_clock::now() - t0 < kBudget) {
    exit_code = testing::WaitExit(pid, 20ms);
    if (exit_code) break;
    auto m = testing::Scrape(port, 500);
    if (!m) continue;
    exposition = *m;
    auto idle_after = [&](const std::string& text) -> std::optional<size_t> {
      if (MetricSum(text, "combwatch_scan_in_progress").value_or(1) != 0) return std::nullopt;
      const size_t ended = size_t(MetricSum(text, "combwatch_scans_total").value_or(0));
      if (ended != Occurrences(testing::ReadFile(work / "combwatchd.log"), "recorder: scan started")) return std::nullopt;
      return ended;
    };
    const auto ended = idle_after(exposition);
    if (!ended || *ended == 0 || *ended > total || samples[*ended]) continue;
    if (HistoryRows(state / "history.db") < *ended) continue;  // the finisher's history write is still to come
    auto sample = Sample(pid);
    auto confirm = testing::Scrape(port, 500);
    if (!sample || !confirm || idle_after(*confirm) != ended) continue;  // the next scan began: not idle
    samples[*ended] = sample;
    exposition = *confirm;
    const double elapsed = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf("%5zu %9lld %5lld %8lld %9.1f\n", *ended, (long long)sample->rss_kb, (long long)sample->fds,
                (long long)sample->threads, elapsed);
    std::fflush(stdout);
  }
  if (!exit_code) {
    testing::KillGroup(pid, SIGKILL);
    testing::WaitExit(pid, 10s);
  }
  const std::string log = testing::ReadFile(work / "combwatchd.log");
  ASSERT_EQ(exit_code, std::optional<int>(0)) << log;

  // The windows, each with enough idle samples.
  size_t sampled = 0;
  for (size_t n = 1; n <= total; ++n) {
    if (samples[n]) ++sampled;
    else std::printf("%5zu %9s %5s %8s\n", n, "-", "-", "-");
  }
  auto window = [&](size_t first) {
    ProcessSample peak;
    std::set<int64_t> fds, threads;
    size_t count = 0;
    for (size_t n = first; n < first + kWindow; ++n) {
      if (!samples[n]) continue;
      ++count;
      peak.rss_kb = std::max(peak.rss_kb, samples[n]->rss_kb);
      fds.insert(samples[n]->fds);
      threads.insert(samples[n]->threads);
    }
    EXPECT_GE(count, kMinSamples) << "too few idle samples in scans " << first << "-" << first + kWindow - 1;
    if (count == 0) fds.insert(-1), threads.insert(-1);
    return std::tuple{peak.rss_kb, fds, threads};
  };
  if (kCheckFlatness) {
    const auto [rss_first, fds_first, threads_first] = window(kWarmUp + 1);
    const auto [rss_last, fds_last, threads_last] = window(total - kWindow);
    std::printf("soak: %zu scans, %zu sampled idle; scans %zu-%zu: peak RSS %lld KiB; "
                "scans %zu-%zu: peak RSS %lld KiB; fds %lld; threads %lld\n",
                total, sampled, kWarmUp + 1, kWarmUp + kWindow, (long long)rss_first, total - kWindow, total - 1,
                (long long)rss_last, (long long)*fds_last.begin(), (long long)*threads_last.begin());
    const int64_t rss_allowance_kb = std::max<int64_t>(16 * 1024, rss_first / 10);
    EXPECT_LE(rss_last, rss_first + rss_allowance_kb) << "resident memory grows";
    EXPECT_EQ(fds_first.size(), 1u) << "open fds vary after warm-up";
    EXPECT_EQ(fds_last, fds_first) << "open fds grow";
    EXPECT_EQ(threads_first.size(), 1u) << "threads vary after warm-up";
    EXPECT_EQ(threads_last, threads_first) << "threads grow";
    for (size_t n = kWarmUp + 1; n < total; ++n) {
      if (!samples[n]) continue;
      EXPECT_EQ(samples[n]->fds, *fds_first.begin()) << "after scan " << n;
      EXPECT_EQ(samples[n]->threads, *threads_first.begin()) << "after scan " << n;
    }
  }

  // Every scan's metrics and history row.
  EXPECT_EQ(MetricSum(exposition, "combwatch_scans_total", "outcome=\"complete\""), double(total)) << exposition;
  EXPECT_EQ(MetricSum(exposition, "combwatch_frames_total"), double(total * frames_per_scan)) << exposition;
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok()) << db.error().message;
  auto rows = (*db)->Scans();
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->size(), total);
  std::set<std::string> ids;
  for (const auto& r : *rows) {
    EXPECT_EQ(r.outcome, ScanOutcome::kComplete) << r.scan_id;
    EXPECT_EQ(r.frames, int64_t(frames_per_scan)) << r.scan_id;
    EXPECT_TRUE(ids.insert(r.scan_id).second) << r.scan_id << " twice";
    EXPECT_TRUE(fs::exists(state / "diagnostics" / r.scan_id / "diagnostics.json")) << r.scan_id;
  }
}

}  // namespace
}  // namespace combwatch
