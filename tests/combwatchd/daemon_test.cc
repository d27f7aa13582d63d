// combwatchd end to end, over replayed sim scans: the real binary, a real
// Prometheus server scraping it, the systemd notify protocol, SIGTERM in the
// middle of a scan, and a restart with a mapping job pending.
#include <signal.h>
#include <unistd.h>

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/history/history.h"
#include "tests/support/http_client.h"
#include "tests/support/notify_listener.h"
#include "tests/support/fused_map.h"
#include "tests/support/process.h"
#include "tests/support/prometheus_server.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch {
namespace {

using namespace std::chrono_literals;
using testing::BinaryPath;

std::string Bin(const std::string& name) { return BinaryPath(name).string(); }

// A sim scan (small preset) written once per test binary run and reused.
fs::path SimScan(const std::string& name, uint64_t seed, const std::vector<std::string>& extra = {}) {
  const fs::path dir = testing::TempDir("daemon_scans_" + name) / name;
  std::vector<std::string> args = {Bin("combwatch"), "sim", "--preset", "small", "--seed", std::to_string(seed),
                                   "--scan-id", name, "--out", dir.string(), "-q", "--threads", "2"};
  args.insert(args.end(), extra.begin(), extra.end());
  const pid_t pid = testing::Spawn(args);
  EXPECT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  return dir;
}

Diagnosis DiagnoseWithCli(const fs::path& scan, const std::string& name) {
  const fs::path out = testing::TempDir("daemon_diag_" + name);
  const pid_t pid = testing::Spawn({Bin("combwatch"), "diagnose", scan.string(), "--out", out.string(), "-q"});
  EXPECT_EQ(testing::WaitExit(pid, 120s), std::optional<int>(0));
  auto d = ReadDiagnosisFile(out / "diagnostics.json");
  EXPECT_TRUE(d.ok()) << d.error().message;
  return d.ok() ? *d : Diagnosis{};
}

std::vector<std::string> DaemonArgs(const std::vector<fs::path>& scans, const fs::path& state, int port) {
  std::vector<std::string> a = {Bin("combwatchd"), "--state-dir", state.string(), "--metrics-bind",
                                "127.0.0.1:" + std::to_string(port), "--log-level", "debug", "--replay"};
  for (const auto& s : scans) a.push_back(s.string());
  return a;
}

bool Near(double a, double b) { return std::abs(a - b) <= 1e-9 * std::max(1.0, std::abs(b)); }

std::optional<double> One(testing::PrometheusServer& prom, const std::string& q) {
  auto r = prom.WaitForQuery(q, 20000);
  if (!r.ok() || r->empty()) {
    ADD_FAILURE() << "no result for " << q << (r.ok() ? "" : ": " + r.error().message);
    return std::nullopt;
  }
  return r->front().value;
}

TEST(Daemon, ReplayedScansReachPrometheusWithTheNumbersDiagnoseComputes) {
  if (!testing::PrometheusServer::Available()) GTEST_SKIP() << "prometheus is not installed";
  const fs::path s1 = SimScan("alpha", 11), s2 = SimScan("bravo", 12);
  const Diagnosis d2 = DiagnoseWithCli(s2, "bravo");
  const Diagnosis d1 = DiagnoseWithCli(s1, "alpha");
  const fs::path work = testing::TempDir("daemon_prom");
  const int port = testing::FreeLoopbackPort();
  testing::PrometheusServerOptions po;
  po.targets = {"127.0.0.1:" + std::to_string(port)};
  po.work_dir = work;
  auto prom = testing::PrometheusServer::Start(po);
  ASSERT_TRUE(prom.ok()) << prom.error().message;
  // Prometheus applies new targets after its discovery throttle (~5 s): wait
  // for its first scrape attempt (up = 0, nothing listens yet) so the daemon's
  // final scrape window is enough.
  auto up = (*prom)->WaitForQuery("up", 60000);
  ASSERT_TRUE(up.ok() && !up->empty());

  auto args = DaemonArgs({s1, s2}, work / "state", port);
  for (const char* a : {"--exit-after-replay", "--no-mapping", "--final-scrape-seconds", "4"}) args.push_back(a);
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  const pid_t pid = testing::Spawn(args, so);
  ASSERT_GT(pid, 0);

  // Both scans complete, as Prometheus sees it.
  auto scans = (*prom)->WaitForQuery("sum(combwatch_scans_total{outcome=\"complete\"}) == 2", 120000);
  ASSERT_TRUE(scans.ok() && !scans->empty()) << testing::ReadFile(work / "combwatchd.log");

  // The exposition itself is clean for promtool.
  auto metrics = testing::HttpRequest("127.0.0.1", port, "GET", "/metrics");
  ASSERT_TRUE(metrics.ok());
  {
    std::ofstream(work / "exposition.txt") << metrics->body;
    const int rc = std::system(("promtool check metrics < " + (work / "exposition.txt").string() + " > " +
                                (work / "promtool.txt").string() + " 2>&1").c_str());
    EXPECT_EQ(rc, 0) << testing::ReadFile(work / "promtool.txt");
  }

  // The last scan's gauges are bravo's, exactly as `combwatch diagnose` computed them.
  const ScanSummary& s = d2.summary;
  const std::string sel = "{robot=\"" + d2.robot + "\",side=\"" + d2.side + "\"";
  auto g = [&](const std::string& name, const std::string& labels = "") {
    return One(**prom, name + sel + labels + "}");
  };
  EXPECT_TRUE(Near(g("combwatch_scan_registration_success_ratio", ",kind=\"intra\"").value_or(-1), s.success_ratio));
  EXPECT_TRUE(Near(g("combwatch_scan_odometry_correction_pixels", ",axis=\"x\",stat=\"median\"").value_or(-1),
                   s.correction_x.median));
  EXPECT_TRUE(Near(g("combwatch_scan_odometry_correction_pixels", ",axis=\"norm\",stat=\"p95\"").value_or(-1),
                   s.correction_norm.p95));
  EXPECT_TRUE(Near(g("combwatch_scan_drift_pixels_per_step", ",axis=\"x\",direction=\"reverse\"").value_or(-1),
                   s.reverse.drift_px_per_step[0]));
  EXPECT_TRUE(Near(g("combwatch_scan_affine_deviation", ",stat=\"median\"").value_or(-1), s.affine_deviation.median));
  EXPECT_TRUE(Near(g("combwatch_scan_frames").value_or(-1), double(s.frames)));
  EXPECT_TRUE(Near(g("combwatch_scan_pairs", ",kind=\"intra\"").value_or(-1), double(s.pairs)));
  // Frames: every frame of both scans went through.
  EXPECT_TRUE(Near(One(**prom, "sum(combwatch_frames_total)").value_or(-1), double(d1.summary.frames + s.frames)));

  EXPECT_EQ(testing::WaitExit(pid, 60s), std::optional<int>(0)) << testing::ReadFile(work / "combwatchd.log");

  // Both scans recorded complete (renamed, no .partial) and in the history with alpha's figures too.
  EXPECT_TRUE(fs::exists(work / "state/scans/alpha/frames.csv"));
  EXPECT_TRUE(fs::exists(work / "state/scans/bravo/frames.csv"));
  auto db = HistoryDb::Open(work / "state/history.db", {.read_only = true});
  ASSERT_TRUE(db.ok()) << db.error().message;
  auto rows = (*db)->Scans();
  ASSERT_TRUE(rows.ok());
  ASSERT_EQ(rows->size(), 2u);
  for (const auto& r : *rows) {
    const Diagnosis& d = r.scan_id == "alpha" ? d1 : d2;
    EXPECT_EQ(r.outcome, ScanOutcome::kComplete);
    EXPECT_TRUE(Near(r.summary.success_ratio, d.summary.success_ratio)) << r.scan_id;
    EXPECT_TRUE(Near(r.summary.correction_norm.median, d.summary.correction_norm.median)) << r.scan_id;
  }
  auto integrity = (*db)->IntegrityCheck();
  ASSERT_TRUE(integrity.ok());
  EXPECT_EQ(*integrity, "ok");
}

TEST(Daemon, SpeaksTheSystemdNotifyProtocol) {
  const fs::path s1 = SimScan("notify", 21);
  const fs::path work = testing::TempDir("daemon_notify");
  auto listener = testing::NotifyListener::Create();
  ASSERT_TRUE(listener.ok()) << listener.error().message;
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  so.env["NOTIFY_SOCKET"] = (*listener)->socket_name();
  so.env["WATCHDOG_USEC"] = "2000000";  // 2 s: pings every second
  so.set_watchdog_pid = true;
  auto args = DaemonArgs({s1}, work / "state", testing::FreeLoopbackPort());
  args.push_back("--no-mapping");
  const pid_t pid = testing::Spawn(args, so);
  ASSERT_GT(pid, 0);
  ASSERT_TRUE((*listener)->WaitFor("READY", "1", 30s)) << testing::ReadFile(work / "combwatchd.log");
  // Watchdog cadence: three pings (one a second; 10 s is generous), none
  // further apart than the timeout (checked below on every ping received).
  for (int k = 0; k < 3; ++k) ASSERT_TRUE((*listener)->WaitFor("WATCHDOG", "1", 10s)) << "ping " << k;
  kill(pid, SIGHUP);
  ASSERT_TRUE((*listener)->WaitFor("RELOADING", "1", 10s));
  ASSERT_TRUE((*listener)->WaitFor("READY", "1", 10s));
  kill(pid, SIGTERM);
  ASSERT_TRUE((*listener)->WaitFor("STOPPING", "1", 10s));
  EXPECT_EQ(testing::WaitExit(pid, 30s), std::optional<int>(0)) << testing::ReadFile(work / "combwatchd.log");
  (*listener)->Drain();
  std::vector<int64_t> pings;
  bool reloading_has_monotonic = false;
  for (const auto& m : (*listener)->messages()) {
    if (m.Has("WATCHDOG", "1")) pings.push_back(m.received_ns);
    if (m.Has("RELOADING", "1")) reloading_has_monotonic = m.fields.count("MONOTONIC_USEC") > 0;
    EXPECT_EQ(m.sender_pid, pid);
  }
  EXPECT_TRUE(reloading_has_monotonic);
  ASSERT_GE(pings.size(), 3u);
  for (size_t k = 1; k < pings.size(); ++k) EXPECT_LT(pings[k] - pings[k - 1], 2'000'000'000) << "ping " << k;
}

// Frames in frames.csv of a scan directory.
size_t FramesListed(const fs::path& scan) {
  std::ifstream in(scan / "frames.csv");
  std::string line;
  size_t n = 0;
  while (std::getline(in, line)) ++n;
  return n ? n - 1 : 0;
}

TEST(Daemon, SigtermMidScanParksItAndTheNextStartCarriesOn) {
  const fs::path s1 = SimScan("park", 31);
  const fs::path work = testing::TempDir("daemon_park");
  const fs::path state = work / "state";
  auto args = DaemonArgs({s1}, state, testing::FreeLoopbackPort());
  for (const char* a : {"--no-mapping", "--replay-speed", "1"}) args.push_back(a);  // recorded pace: ~5 s per row
  testing::SpawnOptions so;
  so.output = work / "first.log";
  const pid_t pid = testing::Spawn(args, so);
  ASSERT_GT(pid, 0);
  const fs::path partial = state / "scans/park.partial";
  const auto deadline = std::chrono::steady_clock::now() + 60s;
  while (FramesListed(partial) < 3 && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(50ms);
  ASSERT_GE(FramesListed(partial), 3u) << testing::ReadFile(work / "first.log");
  kill(pid, SIGTERM);
  EXPECT_EQ(testing::WaitExit(pid, 30s), std::optional<int>(0)) << testing::ReadFile(work / "first.log");

  // Kept as .partial, marked interrupted, never renamed complete; every listed frame readable.
  EXPECT_FALSE(fs::exists(state / "scans/park"));
  EXPECT_TRUE(fs::exists(partial / "interrupted"));
  auto scan = LoadScan(partial);
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  ASSERT_GE(scan->frames.size(), 3u);
  for (size_t k = 0; k < scan->frames.size(); ++k) EXPECT_TRUE(LoadFrameImage(*scan, k).ok()) << k;

  // The next start records the same scan again, completely, beside the parked one.
  auto again = DaemonArgs({s1}, state, testing::FreeLoopbackPort());
  for (const char* a : {"--no-mapping", "--exit-after-replay", "--final-scrape-seconds", "0"}) again.push_back(a);
  so.output = work / "second.log";
  const pid_t pid2 = testing::Spawn(again, so);
  EXPECT_EQ(testing::WaitExit(pid2, 120s), std::optional<int>(0)) << testing::ReadFile(work / "second.log");
  EXPECT_TRUE(fs::exists(partial / "interrupted"));
  EXPECT_EQ(FramesListed(state / "scans/park-1"), 24u);
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok());
  auto parked = (*db)->FindScan("park");
  ASSERT_TRUE(parked.ok() && *parked);
  EXPECT_EQ((**parked).outcome, ScanOutcome::kInterrupted);
  auto complete = (*db)->FindScan("park-1");
  ASSERT_TRUE(complete.ok() && *complete);
  EXPECT_EQ((**complete).outcome, ScanOutcome::kComplete);
}

TEST(Daemon, MappingJobSurvivesAKilledDaemonAndRunsToTheEndOnce) {
  const fs::path s1 = SimScan("mapjob", 41);
  const fs::path work = testing::TempDir("daemon_mapjob");
  const fs::path state = work / "state";
  // A stand-in for `combwatch map`: logs each start and end; the first run hangs.
  const fs::path script = work / "fake-map.sh";
  {
    std::ofstream f(script);
    f << "#!/bin/sh\n"
      << "# argv: map SCAN --out DIR --threads 1\n"
      << "echo \"start $2\" >> " << (work / "runs.log").string() << "\n"
      << "if [ ! -e " << (work / "second").string() << " ]; then sleep 600; fi\n"
      << "echo done > \"$4/report.json\"\n"
      << "echo \"end $2\" >> " << (work / "runs.log").string() << "\n";
  }
  fs::permissions(script, fs::perms::owner_all);
  const fs::path config = work / "combwatchd.toml";
  std::ofstream(config) << "[mapping]\nbackend = \"local\"\ncommand = \"" << script.string() << "\"\n";

  auto args = DaemonArgs({s1}, state, testing::FreeLoopbackPort());
  args.insert(args.begin() + 1, {"--config", config.string()});
  testing::SpawnOptions so;
  so.output = work / "first.log";
  const pid_t pid = testing::Spawn(args, so);
  const auto deadline = std::chrono::steady_clock::now() + 120s;
  while (testing::ReadFile(work / "runs.log").find("start") == std::string::npos &&
         std::chrono::steady_clock::now() < deadline)
    std::this_thread::sleep_for(100ms);
  ASSERT_NE(testing::ReadFile(work / "runs.log").find("start"), std::string::npos) << testing::ReadFile(work / "first.log");
  testing::KillGroup(pid, SIGKILL);  // power cut: the daemon and its job die together
  testing::WaitExit(pid, 10s);

  std::ofstream(work / "second") << "1";
  // The next start (recording one more scan) runs the killed job again, then the new one.
  const fs::path s2 = SimScan("mapjob2", 42);
  auto again = DaemonArgs({s2}, state, testing::FreeLoopbackPort());
  again.insert(again.begin() + 1, {"--config", config.string()});
  for (const char* a : {"--exit-after-replay", "--wait-for-mapping", "--final-scrape-seconds", "0"}) again.push_back(a);
  so.output = work / "second.log";
  const pid_t pid2 = testing::Spawn(again, so);
  EXPECT_EQ(testing::WaitExit(pid2, 120s), std::optional<int>(0)) << testing::ReadFile(work / "second.log");

  const std::string runs = testing::ReadFile(work / "runs.log");
  auto count = [&](const std::string& what) {
    size_t n = 0;
    for (size_t p = runs.find(what); p != std::string::npos; p = runs.find(what, p + 1)) ++n;
    return n;
  };
  const std::string first = (state / "scans/mapjob").string() + "\n", second = (state / "scans/mapjob2").string() + "\n";
  EXPECT_EQ(count("start " + first), 2u) << runs;  // the killed run and the rerun
  EXPECT_EQ(count("end " + first), 1u) << runs;    // finished exactly once
  EXPECT_EQ(count("start " + second), 1u) << runs;
  EXPECT_EQ(count("end " + second), 1u) << runs;
  EXPECT_TRUE(fs::exists(state / "maps/mapjob/report.json"));
  EXPECT_TRUE(fs::exists(state / "maps/mapjob2/report.json"));
  EXPECT_FALSE(fs::exists(state / "maps/mapjob.partial"));
  auto db = HistoryDb::Open(state / "history.db", {.read_only = true});
  ASSERT_TRUE(db.ok());
  auto jobs = (*db)->Jobs();
  ASSERT_TRUE(jobs.ok());
  ASSERT_EQ(jobs->size(), 2u);
  for (const auto& j : *jobs) EXPECT_EQ(j.state, JobState::kDone) << j.scan_id;
}

// combwatchd with `config` (WORK/combwatchd.toml) replays `scans` into
// WORK/state, waits for their mapping jobs and exits; its log and status.
struct DaemonRun {
  fs::path state;
  std::string log;
  std::optional<int> exit;
};
DaemonRun ReplayAndMap(const std::vector<fs::path>& scans, const fs::path& work, const std::string& config,
                       std::chrono::seconds timeout) {
  DaemonRun run;
  run.state = work / "state";
  std::ofstream(work / "combwatchd.toml") << config;
  auto args = DaemonArgs(scans, run.state, testing::FreeLoopbackPort());
  args.insert(args.begin() + 1, {"--config", (work / "combwatchd.toml").string()});
  for (const char* a : {"--exit-after-replay", "--wait-for-mapping", "--final-scrape-seconds", "0"}) args.push_back(a);
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  run.exit = testing::WaitExit(testing::Spawn(args, so), timeout);
  run.log = testing::ReadFile(so.output);
  return run;
}

// After the mapping job (the real `combwatch map`), the scan's report is
// drawn again on the map: footprints from its poses over its mosaic preview,
// copied into the report folder that /scans/ serves.
TEST(Daemon, TheReportIsRedrawnOnTheMapAfterTheMappingJob) {
  const fs::path scan = SimScan("redraw", 44);
  const DaemonRun run = ReplayAndMap({scan}, testing::TempDir("daemon_redraw"), "[mapping]\nbackend = \"local\"\n", 180s);
  ASSERT_EQ(run.exit, std::optional<int>(0)) << run.log;
  const fs::path& state = run.state;
  const std::string& log = run.log;
  EXPECT_NE(log.find("report redrawn on the map"), std::string::npos) << log;
  const fs::path report = state / "diagnostics/redraw";
  ASSERT_TRUE(fs::exists(state / "maps/redraw/preview.png")) << log;
  EXPECT_TRUE(fs::exists(report / "mosaic-preview.jpg"));
  const std::string page = testing::ReadFile(report / "index.html");
  EXPECT_NE(page.find("\"pose_source\":\"the mapping job's poses.csv\""), std::string::npos);
  EXPECT_NE(page.find("\"preview\":{\"height\":"), std::string::npos);
  EXPECT_NE(page.find("\"source\":\"history\""), std::string::npos) << "still quotes the recorded verdict";
}

// mapping.fuse_last = 2: after the second scan of one comb is mapped, the
// daemon fuses the two maps (the comb 1.2 mm elsewhere the second time) into
// maps/fused-ROBOT-SIDE, the newest map the reference.
TEST(Daemon, FusesTheLastMapsOfOneComb) {
  const fs::path first = SimScan("fuse1", 61, {"--comb-seed", "9"});
  const fs::path second = SimScan("fuse2", 62, {"--comb-seed", "9", "--comb-offset-mm", "1.2", "-0.4"});
  const DaemonRun run = ReplayAndMap({first, second}, testing::TempDir("daemon_fuse"),
                                     "[mapping]\nbackend = \"local\"\nfuse_last = 2\n", 300s);
  ASSERT_EQ(run.exit, std::optional<int>(0)) << run.log;
  const fs::path& state = run.state;
  const std::string& log = run.log;
  // The first scan's comb lies 1.2 mm (30 px) further left against the gantry: +30 px into the second's world.
  const std::optional<fs::path> fused = testing::ExpectFusedMapOfTwo(state, "fuse2", 30, log);
  ASSERT_TRUE(fused);
  // The second scan's report, redrawn once the fusion is in, links its
  // map's viewer and the fused map under /maps/; the first scan's page was
  // written before any fusion and links its own map only.
  const std::string fused_link = "\"fused\":\"/maps/" + fused->filename().string() + "/\"";
  const std::string second_page = testing::ReadFile(state / "diagnostics/fuse2/index.html");
  EXPECT_NE(second_page.find("\"mosaic\":\"/maps/fuse2/\""), std::string::npos);
  EXPECT_NE(second_page.find(fused_link), std::string::npos) << log;
  const std::string first_page = testing::ReadFile(state / "diagnostics/fuse1/index.html");
  EXPECT_NE(first_page.find("\"mosaic\":\"/maps/fuse1/\""), std::string::npos);
  EXPECT_EQ(first_page.find(fused_link), std::string::npos);
}

TEST(Daemon, BadConfigurationExitsWithExConfigNamingTheKey) {
  const fs::path work = testing::TempDir("daemon_badconfig");
  std::ofstream(work / "bad.toml") << "[camera]\nexposure_us = -5\n";
  testing::SpawnOptions so;
  so.output = work / "out.log";
  const pid_t pid = testing::Spawn({Bin("combwatchd"), "--config", (work / "bad.toml").string(), "--check-config"}, so);
  EXPECT_EQ(testing::WaitExit(pid, 30s), std::optional<int>(78));
  const std::string out = testing::ReadFile(work / "out.log");
  EXPECT_NE(out.find("camera.exposure_us"), std::string::npos) << out;
  EXPECT_NE(out.find(":2"), std::string::npos) << out;  // the line
}

}  // namespace
}  // namespace combwatch
