// Faults injected through the replay driver and damaged recorded files, each
// with its defined outcome: the daemon keeps running, records what it can,
// counts what it could not, and says so.
#include <signal.h>
#include <sqlite3.h>

#include <gtest/gtest.h>

#include <cmath>
#include <fstream>
#include <functional>
#include <map>
#include <optional>
#include <regex>
#include <thread>

#include <nlohmann/json.hpp>

#include "core/scan/can.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/history/history.h"
#include "tests/combwatchd/daemon_support.h"
#include "tests/support/fake_gv_camera.h"
#include "tests/support/http_client.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch {
namespace {

using namespace std::chrono_literals;

using testing::Bin;

fs::path SmallScan(const fs::path& dir, const std::string& id, uint64_t seed) {
  testing::SmallScan(dir, id, seed);
  return dir;
}

// Sum of a metric's samples (all label sets, or those matching the filter).
// A metric that is absent fails the test (every series the daemon exports,
// the known label values included, exists from the start at 0) and reads NaN,
// so no comparison with it can pass.
double MetricSum(const std::string& exposition, const std::string& name, const std::string& label_filter = "") {
  const std::optional<double> sum = testing::MetricSum(exposition, name, label_filter);
  EXPECT_TRUE(sum.has_value()) << name << (label_filter.empty() ? "" : "{" + label_filter + "}")
                               << " is not in the exposition";
  return sum.value_or(std::nan(""));
}

struct DaemonRun {
  int exit_code = -1;
  std::string log;
  std::string exposition;  // /metrics during the final scrape window
  std::vector<std::string> expositions;  // every successful scrape, in order (~3 per second)
  fs::path state;
};

// Replays `scans` with the given faults file (optional) until the end, scraping
// /metrics once during the final window. `while_running(port)` is called at
// every poll of the running daemon.
DaemonRun Replay(const fs::path& work, const std::vector<fs::path>& scans, const std::string& faults_json = "",
                 std::vector<std::string> extra = {}, const std::function<void(int)>& while_running = nullptr) {
  DaemonRun r;
  r.state = work / "state";
  const int port = testing::FreeLoopbackPort();
  std::vector<std::string> args = {Bin("combwatchd"), "--state-dir", r.state.string(), "--metrics-bind",
                                   "127.0.0.1:" + std::to_string(port), "--no-mapping", "--exit-after-replay",
                                   "--final-scrape-seconds", "3"};
  if (!faults_json.empty()) {
    std::ofstream(work / "faults.json") << faults_json;
    args.push_back("--replay-faults");
    args.push_back((work / "faults.json").string());
  }
  for (auto& e : extra) args.push_back(std::move(e));
  if (!scans.empty()) args.push_back("--replay");  // else the configuration in `extra` names them
  for (const auto& s : scans) args.push_back(s.string());
  testing::SpawnOptions so;
  so.output = work / "combwatchd.log";
  const pid_t pid = testing::Spawn(args, so);
  // Scrape until the daemon has finished (the last good exposition counts).
  for (;;) {
    auto done = testing::WaitExit(pid, 300ms);
    if (done) {
      r.exit_code = *done;
      break;
    }
    auto m = testing::HttpRequest("127.0.0.1", port, "GET", "/metrics", "", 1000);
    if (m.ok() && m->status == 200) {
      r.exposition = m->body;
      r.expositions.push_back(m->body);
    }
    if (while_running) while_running(port);
  }
  r.log = testing::ReadFile(work / "combwatchd.log");
  return r;
}

// DIR/combwatchd.toml holding `toml` (DIR created); its path, for --config.
fs::path ConfigFile(const fs::path& dir, const std::string& toml) {
  fs::create_directories(dir);
  std::ofstream(dir / "combwatchd.toml") << toml;
  return dir / "combwatchd.toml";
}

std::optional<Diagnosis> DiagnosisOf(const DaemonRun& r, const std::string& scan_id) {
  auto d = ReadDiagnosisFile(r.state / "diagnostics" / scan_id / "diagnostics.json");
  if (!d.ok()) return std::nullopt;
  return *d;
}

size_t RecordedFrames(const fs::path& scan) {
  auto s = LoadScan(scan);
  return s.ok() ? s->frames.size() : 0;
}

TEST(DaemonFaults, CameraDisconnectMidScanReconnectsAndTheScanCompletes) {
  const fs::path work = testing::TempDir("faults_disconnect");
  const fs::path scan = SmallScan(work / "scan", "disc", 61);
  const DaemonRun r = Replay(work, {scan}, R"({"disconnects": [{"before_frame": 8, "grab_errors": 3}]})");
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_GE(MetricSum(r.exposition, "combwatch_camera_reconnects_total"), 1.0) << r.exposition;
  EXPECT_EQ(RecordedFrames(r.state / "scans/disc"), 24u) << r.log;  // no frame lost to the disconnect
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_scans_total", "outcome=\"complete\""), 1.0);
}

TEST(DaemonFaults, DroppedAndWrongSizeFramesAreCountedAndTheRestRecorded) {
  const fs::path work = testing::TempDir("faults_frames");
  const fs::path scan = SmallScan(work / "scan", "frames", 62);
  const DaemonRun r = Replay(work, {scan}, R"({"drop_frames": [5], "wrong_size_frames": [9]})");
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(RecordedFrames(r.state / "scans/frames"), 22u) << r.log;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_frames_dropped_total", "reason=\"device_gap\""), 1.0) << r.exposition;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_frames_dropped_total", "reason=\"wrong_format\""), 1.0) << r.exposition;
  auto d = DiagnosisOf(r, "frames");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->summary.frames, 22u);
  EXPECT_GT(d->summary.successes, 0u);
  // The operator's page beside diagnostics.json, with the verdict the
  // history row holds (docs/report.md).
  const std::string page = testing::ReadFile(r.state / "diagnostics/frames/index.html");
  EXPECT_NE(page.find("\"scan_id\":\"frames\""), std::string::npos);
  EXPECT_NE(page.find("\"source\":\"history\""), std::string::npos);
  EXPECT_TRUE(fs::exists(r.state / "diagnostics/frames/uplot/uPlot.iife.min.js"));
  auto h = HistoryDb::Open(r.state / "history.db", {.read_only = true});
  ASSERT_TRUE(h.ok());
  auto row = (*h)->FindScan("frames");
  ASSERT_TRUE(row.ok() && *row);
  EXPECT_FALSE((*row)->health.empty());
  EXPECT_NE(page.find("\"recorded\":" + nlohmann::json((*row)->health).dump()), std::string::npos)
      << "the page quotes the history's verdict";
}

// The reports under /scans/ beside /metrics (docs/report.md): the index
// lists the scan with the verdict its history row holds, /scans/ID/ is that
// scan's report, HEAD answers without a body, and nothing outside the
// reports folder can be reached: "..", encoded "%2e%2e" and "%2f", absolute
// paths, hidden names and symlinks (a file and a folder leading out) are 404.
TEST(DaemonFaults, ReportsAreServedBesideMetricsAndNothingElseIs) {
  const fs::path work = testing::TempDir("faults_reports");
  const fs::path scan = SmallScan(work / "scan", "reports", 63);
  const fs::path diagnostics = work / "state/diagnostics";
  fs::create_directories(diagnostics);
  fs::create_directories(work / "outside");
  { std::ofstream(work / "outside/index.html") << "outside"; }
  fs::create_symlink("../history.db", diagnostics / "leak.db");
  fs::create_symlink(work / "outside", diagnostics / "evil");
  std::map<std::string, testing::HttpResponse> got;
  const std::vector<std::string> refused = {
      "/scans/../history.db",        "/scans/%2e%2e/history.db",         "/scans/%2E%2E/history.db",
      "/scans/reports/../../history.db", "/scans/reports/%2e%2e/%2e%2e/history.db", "/scans/%2e%2e%2fhistory.db",
      "/scans//etc/passwd",          "/scans/%2fetc%2fpasswd",           "/scans/" + work.string() + "/outside/",
      "/scans/leak.db",              "/scans/evil/",                     "/scans/evil/index.html",
      "/scans/evil",
      "/scans/nope/",                "/scans/reports/.hidden",
      "/scans/%252e%252e/history.db", "/maps/../history.db", "/maps/%2e%2e/history.db",
      "/maps/%2e%2e%2fhistory.db",   "/maps/nope/"};
  auto probe = [&](int port) {
    if (!got.empty()) return;
    auto index = testing::HttpRequest("127.0.0.1", port, "GET", "/scans/", "", 1000);
    if (!index.ok()) return;
    // Listed as soon as its report is written; its history row (the health
    // cell) follows when the scan is recorded: wait for both (the daemon
    // serves for --final-scrape-seconds after the scan).
    const size_t listed = index->body.find("data-scan=\"reports\"");
    if (listed == std::string::npos) return;
    if (index->body.substr(listed, index->body.find("</tr>", listed) - listed).find("not recorded") != std::string::npos) return;
    got["index"] = *index;
    for (const std::string& t : refused)
      if (auto r = testing::HttpRequest("127.0.0.1", port, "GET", t, "", 1000); r.ok()) got[t] = *r;
    for (const char* t : {"/scans", "/scans/reports", "/scans/reports/", "/scans/reports/diagnostics.json",
                          "/scans/reports/uplot/uPlot.iife.min.js", "/maps", "/maps/"})
      if (auto r = testing::HttpRequest("127.0.0.1", port, "GET", t, "", 1000); r.ok()) got[t] = *r;
    if (auto r = testing::HttpRequest("127.0.0.1", port, "HEAD", "/scans/reports/", "", 1000); r.ok()) got["HEAD"] = *r;
    if (auto r = testing::HttpRequest("127.0.0.1", port, "POST", "/scans/reports/", "x=1", 1000); r.ok()) got["POST"] = *r;
  };
  const DaemonRun r = Replay(work, {scan}, "", {}, probe);
  ASSERT_EQ(r.exit_code, 0) << r.log;
  ASSERT_FALSE(got.empty()) << "the index never listed the scan while the daemon ran\n" << r.log;
  auto h = HistoryDb::Open(r.state / "history.db", {.read_only = true});
  ASSERT_TRUE(h.ok());
  auto row = (*h)->FindScan("reports");
  ASSERT_TRUE(row.ok() && *row);
  ASSERT_FALSE((*row)->worst_health.empty());

  const std::string& index = got["index"].body;
  EXPECT_EQ(got["index"].headers["content-type"], "text/html; charset=utf-8");
  const size_t at = index.find("data-scan=\"reports\"");
  const std::string row_html = index.substr(at, index.find("</tr>", at) - at);
  EXPECT_NE(row_html.find("<a href=\"reports/\">reports</a>"), std::string::npos) << row_html;
  EXPECT_NE(row_html.find(">" + (*row)->worst_health + "</td>"), std::string::npos)
      << "the index shows the history's verdict\n" << row_html;
  EXPECT_EQ(index.find("evil"), std::string::npos) << "a symlinked folder is not listed";

  EXPECT_EQ(got["/scans"].status, 301);
  EXPECT_EQ(got["/scans"].headers["location"], "/scans/");
  EXPECT_EQ(got["/scans/reports"].status, 301);
  EXPECT_EQ(got["/scans/reports"].headers["location"], "/scans/reports/");
  const testing::HttpResponse& page = got["/scans/reports/"];
  EXPECT_EQ(page.status, 200);
  EXPECT_EQ(page.body, testing::ReadFile(r.state / "diagnostics/reports/index.html")) << "the report of that scan";
  EXPECT_NE(page.body.find("\"scan_id\":\"reports\""), std::string::npos);
  EXPECT_NE(page.body.find("\"recorded\":" + nlohmann::json((*row)->health).dump()), std::string::npos)
      << "the page quotes the history's verdict";
  EXPECT_EQ(got["/scans/reports/diagnostics.json"].status, 200);
  EXPECT_EQ(got["/scans/reports/diagnostics.json"].headers["content-type"], "application/json");
  EXPECT_EQ(got["/scans/reports/uplot/uPlot.iife.min.js"].status, 200);
  EXPECT_EQ(got["HEAD"].status, 200);
  EXPECT_EQ(got["HEAD"].headers["content-length"], std::to_string(page.body.size()));
  EXPECT_TRUE(got["HEAD"].body.empty());
  EXPECT_EQ(got["POST"].status, 405);
  // The maps beside the reports (no mapping here: an empty index).
  EXPECT_EQ(got["/maps"].status, 301);
  EXPECT_EQ(got["/maps"].headers["location"], "/maps/");
  EXPECT_EQ(got["/maps/"].status, 200);
  EXPECT_NE(got["/maps/"].body.find("data-total=\"0\""), std::string::npos) << got["/maps/"].body;
  EXPECT_NE(index.find("href=\"/maps/\""), std::string::npos) << "the reports' index links the maps";
  for (const std::string& t : refused) {
    ASSERT_TRUE(got.count(t)) << t;
    EXPECT_EQ(got[t].status, 404) << t << ": " << got[t].body.substr(0, 60);
    EXPECT_EQ(got[t].body.find("SQLite"), std::string::npos) << t;
    EXPECT_EQ(got[t].body.find("root:"), std::string::npos) << t;
    EXPECT_EQ(got[t].body.find("outside"), std::string::npos) << t;
  }
}

// camera.frame_timeout_ms: frames 1..5 of the first row never come (1.5 s
// of silence while the gantry travels 37 mm, more than the 25.6 mm
// footprint). At 600 ms that is one stall (the camera is reopened); the two
// row changes, 2 s each without a frame, are none. At the default 2000 ms
// the same silence is no stall. Paced replays: one as fast as possible
// delivers the reports ahead of the frames and has no silence to judge.
TEST(DaemonFaults, CameraSilentAlongARowIsAStallAndARowChangeIsNot) {
  const fs::path work = testing::TempDir("faults_stall");
  const fs::path scan = SmallScan(work / "scan", "stall", 66);
  const std::string faults = R"({"drop_frames": [1, 2, 3, 4, 5]})";
  const fs::path fast = work / "fast";
  const fs::path config = ConfigFile(fast, "[camera]\nframe_timeout_ms = 600\n");
  const DaemonRun r = Replay(fast, {scan}, faults, {"--replay-speed", "2", "--config", config.string()});
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_camera_stalls_total"), 1.0) << r.log;
  EXPECT_GE(MetricSum(r.exposition, "combwatch_camera_reconnects_total"), 1.0) << r.exposition;
  EXPECT_NE(r.log.find("along its row (camera.frame_timeout_ms = 600): stalled, reopening it"), std::string::npos)
      << r.log;
  EXPECT_EQ(RecordedFrames(r.state / "scans/stall"), 19u) << r.log;  // the reopen loses no frame
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_scans_total", "outcome=\"complete\""), 1.0);

  const fs::path slow = work / "default";
  fs::create_directories(slow);
  const DaemonRun d = Replay(slow, {scan}, faults, {"--replay-speed", "2"});
  ASSERT_EQ(d.exit_code, 0) << d.log;
  EXPECT_EQ(MetricSum(d.exposition, "combwatch_camera_stalls_total"), 0.0) << d.log;
  EXPECT_EQ(RecordedFrames(d.state / "scans/stall"), 19u) << d.log;
}

TEST(DaemonFaults, PositionGapsDuplicatesAndDisorderLoseNoFrame) {
  const fs::path work = testing::TempDir("faults_positions");
  const fs::path scan = SmallScan(work / "scan", "pos", 63);
  auto loaded = LoadScan(scan);
  ASSERT_TRUE(loaded.ok());
  const int64_t reports = int64_t(loaded->positions.size());
  // The last quarter of the reports never arrives: the frames after the last
  // report are recorded but have no bracketing position.
  const std::string faults = "{\"position_gaps\": [{\"first\": " + std::to_string(reports * 3 / 4) +
                             ", \"count\": " + std::to_string(reports) + "}], \"duplicate_timestamps\": [5, 9],"
                             " \"out_of_order\": [20]}";
  const DaemonRun r = Replay(work, {scan}, faults);
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(RecordedFrames(r.state / "scans/pos"), 24u) << r.log;
  auto d = DiagnosisOf(r, "pos");
  ASSERT_TRUE(d);
  EXPECT_LT(d->summary.positioned_frames, d->summary.frames);  // excluded from registration...
  EXPECT_GT(d->summary.positioned_frames, 0u);
  EXPECT_NE(r.log.find("without bracketing position"), std::string::npos) << r.log;  // ...and counted
  EXPECT_NE(r.log.find("duplicated, out of order"), std::string::npos) << r.log;
  // The recorded positions are strictly increasing in time (the file stays valid).
  auto rec = LoadScan(r.state / "scans/pos");
  ASSERT_TRUE(rec.ok());
  for (const auto& issue : rec->issues) EXPECT_EQ(issue.file, "frames.csv") << issue.ToString();
}

TEST(DaemonFaults, DamagedRecordedFilesAreReportedOnceAndTheRestReplayed) {
  const fs::path work = testing::TempDir("faults_files");
  const fs::path scan = SmallScan(work / "scan", "files", 64);
  // Truncated PNG; a PNG header claiming 100000x100000; a row escaping the scan.
  fs::resize_file(scan / "frames/frame_000003.png", 100);
  {
    std::ifstream in(scan / "frames/frame_000007.png", std::ios::binary);
    std::string png((std::istreambuf_iterator<char>(in)), {});
    const uint32_t big = 100000;
    for (int b = 0; b < 4; ++b) {
      png[16 + b] = char((big >> (24 - 8 * b)) & 0xff);  // IHDR width
      png[20 + b] = char((big >> (24 - 8 * b)) & 0xff);  // IHDR height
    }
    std::ofstream(scan / "frames/frame_000007.png", std::ios::binary) << png;
  }
  {
    std::ofstream f(scan / "frames.csv", std::ios::app);
    f << "24,1723716009253000100,../../etc/passwd\n";
  }
  const DaemonRun r = Replay(work, {scan});
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(RecordedFrames(r.state / "scans/files"), 22u) << r.log;
  EXPECT_NE(r.log.find("passwd"), std::string::npos) << r.log;  // the escaping row is named
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_frames_dropped_total", "reason=\"unreadable\""), 2.0) << r.exposition;
  EXPECT_FALSE(fs::exists(r.state / "scans/etc"));
  auto d = DiagnosisOf(r, "files");
  ASSERT_TRUE(d);
  EXPECT_GT(d->summary.successes, 0u);
}

TEST(DaemonFaults, LockedHistoryIsRetriedAndNothingIsLost) {
  const fs::path work = testing::TempDir("faults_sqlite");
  const fs::path a = SmallScan(work / "a", "lock-a", 65);
  // Create the database first (one short run), then hold an exclusive lock
  // through the next run's scan end, longer than the 5 s busy timeout.
  DaemonRun first = Replay(work, {a});
  ASSERT_EQ(first.exit_code, 0) << first.log;
  const fs::path b = SmallScan(work / "b", "lock-b", 66);
  fs::remove(work / "combwatchd.log");
  // Once the daemon is up (it has opened the history), lock the database
  // while the paced scan ends, until the daemon's write has timed out.
  bool storage_error_seen = false;
  std::thread release([&] {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (testing::ReadFile(work / "combwatchd.log").find("ready") == std::string::npos &&
           std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(50ms);
    sqlite3* db = nullptr;
    if (sqlite3_open((first.state / "history.db").c_str(), &db) != SQLITE_OK) return;
    sqlite3_busy_timeout(db, 10000);
    if (sqlite3_exec(db, "BEGIN EXCLUSIVE", nullptr, nullptr, nullptr) == SQLITE_OK) {
      // Held until the daemon says it gave up for now and will retry (after
      // its 5 s busy timeout): the event under test, not a guessed duration.
      const auto held_until = std::chrono::steady_clock::now() + 60s;
      while (testing::ReadFile(work / "combwatchd.log").find("will retry") == std::string::npos &&
             std::chrono::steady_clock::now() < held_until)
        std::this_thread::sleep_for(50ms);
      // Still held until /metrics rates storage_write ERROR: a history that
      // refuses writes is a storage fault while it lasts.
      const std::string log = testing::ReadFile(work / "combwatchd.log");
      const std::string marker = "serving /metrics on 127.0.0.1:";
      const size_t at = log.find(marker);
      const int port = at == std::string::npos ? 0 : std::atoi(log.c_str() + at + marker.size());
      while (port > 0 && !storage_error_seen && std::chrono::steady_clock::now() < held_until) {
        if (auto m = testing::Scrape(port, 500))
          storage_error_seen =
              testing::MetricSum(*m, "combwatch_health_rule_status", "rule=\"storage_write\"") == std::optional(2.0);
        if (!storage_error_seen) std::this_thread::sleep_for(100ms);
      }
      sqlite3_exec(db, "COMMIT", nullptr, nullptr, nullptr);
    }
    sqlite3_close(db);
  });
  const DaemonRun r = Replay(work, {b}, "", {"--replay-speed", "3"});
  release.join();
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_NE(r.log.find("will retry"), std::string::npos) << r.log;
  EXPECT_TRUE(storage_error_seen) << "storage_write was never ERROR while the history was locked";
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_health_rule_status", "rule=\"storage_write\""), 0.0)
      << "and OK again once the row was written";
  auto h = HistoryDb::Open(r.state / "history.db", {.read_only = true});
  ASSERT_TRUE(h.ok());
  auto rows = (*h)->Scans();
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(rows->size(), 2u);
}

// Host clock steps mid-scan, live-like (paced, so receipt times mean
// something): both clocks 30 s back at frame 8, then the CAN clock alone 20 s
// forward at frame 16. The scan keeps its recorded timeline: no frame is lost,
// every frame keeps its position. With the filter off the same faults lose
// the frames after the backward step.
TEST(DaemonFaults, HostClockStepsLoseNoFrameAndKeepOneTimeline) {
  const fs::path work = testing::TempDir("faults_clock");
  const fs::path scan = SmallScan(work / "scan", "clock", 67);
  auto original = LoadScan(scan);
  ASSERT_TRUE(original.ok());
  ASSERT_EQ(original->frames.size(), 24u);
  const std::string faults = R"({"clock_jumps": [{"at_frame": 8, "step_ms": -30000},
                                                  {"at_frame": 16, "step_ms": 20000, "clocks": "positions"}]})";
  const DaemonRun r = Replay(work, {scan}, faults, {"--replay-speed", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_clock_steps_total", "stream=\"frames\""), 1.0) << r.exposition;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_clock_steps_total", "stream=\"positions\""), 2.0) << r.exposition;
  EXPECT_NE(r.log.find("host clock stepped -"), std::string::npos) << r.log;
  EXPECT_NE(r.log.find("host clock stepped +"), std::string::npos) << r.log;
  auto recorded = LoadScan(r.state / "scans/clock");
  ASSERT_TRUE(recorded.ok());
  EXPECT_TRUE(recorded->issues.empty()) << recorded->issues.front().ToString();
  ASSERT_EQ(recorded->frames.size(), 24u) << r.log;
  // The timeline is the recorded one, within the receipt delays (x speed):
  // 10-20 ms in a plain build, a few hundred ms under a sanitizer, where the
  // daemon lags the replay's pace. The steps were 20 and 30 s; without their
  // removal the frames after the CAN step would be positioned seconds off.
  const double mm_to_px = original->meta.mm_to_px[0];
  double worst_ms = 0, worst_px = 0;
  for (size_t k = 0; k < 24; ++k) {
    const double error_ms =
        std::abs(double(recorded->frames[k].timestamp_ns - original->frames[k].timestamp_ns)) * 1e-6;
    worst_ms = std::max(worst_ms, error_ms);
    ASSERT_TRUE(recorded->frame_position_mm[k] && original->frame_position_mm[k]) << k;
    const auto& a = *recorded->frame_position_mm[k];
    const auto& b = *original->frame_position_mm[k];
    worst_px = std::max(worst_px, std::hypot(a[0] - b[0], a[1] - b[1]) * mm_to_px);
  }
  std::printf("clock steps removed: worst frame time error %.1f ms, worst frame position error %.2f px\n", worst_ms,
              worst_px);
  EXPECT_LT(worst_ms, 1000.0);
  EXPECT_LT(worst_px, 1.0 * 30 * mm_to_px);  // 1 s at the sim gantry's 30 mm/s
  auto d = DiagnosisOf(r, "clock");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->summary.positioned_frames, 24u);

  // The same faults without the filter: the frames after the backward step are lost.
  const fs::path off = work / "off";
  const fs::path config = ConfigFile(off, "[scan]\nclock_step_threshold_ms = 0\n");
  const DaemonRun unfiltered = Replay(off, {scan}, faults, {"--replay-speed", "2", "--config", config.string()});
  ASSERT_EQ(unfiltered.exit_code, 0) << unfiltered.log;
  EXPECT_LT(RecordedFrames(unfiltered.state / "scans/clock"), 24u);
  EXPECT_EQ(MetricSum(unfiltered.exposition, "combwatch_clock_steps_total"), 0.0);
}

// A CAN bus-off mid-scan: error frames, then no position report for 4 s
// (recorded time; the replay runs at twice the pace), then the controller
// restarts. Counted by class, logged once each way, written to can.log, the
// positions component WARN meanwhile and OK after; every frame is recorded.
TEST(DaemonFaults, CanBusOffIsCountedLoggedAndRecorded) {
  const fs::path work = testing::TempDir("faults_busoff");
  const fs::path scan = SmallScan(work / "scan", "busoff", 68);
  const std::string faults = R"({"can_errors": [{"before_report": 150, "class": "bus_off"},
                                                 {"before_report": 350, "class": "restarted"},
                                                 {"before_report": 400, "class": "protocol", "count": 3}],
                                 "position_gaps": [{"first": 150, "count": 200}]})";
  const DaemonRun r = Replay(work, {scan}, faults, {"--replay-speed", "2"});
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_can_errors_total", "class=\"bus_off\""), 1.0) << r.exposition;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_can_errors_total", "class=\"restarted\""), 1.0);
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_can_errors_total", "class=\"protocol\""), 3.0);
  const size_t off = r.log.find("CAN bus-off: the controller left the bus");
  ASSERT_NE(off, std::string::npos) << r.log;
  EXPECT_EQ(r.log.find("CAN bus-off: the controller left the bus", off + 1), std::string::npos);  // once
  const size_t back = r.log.find("position reports again");
  ASSERT_NE(back, std::string::npos) << r.log;
  EXPECT_GT(back, off);
  EXPECT_NE(r.log.find("4.000 s (report time) after the CAN bus-off"), std::string::npos) << r.log;  // 200 reports at 50 Hz
  // Health: some scrape during the gap saw positions WARN; the last one OK.
  const std::string positions = "component=\"positions\"";
  int warned = 0;
  for (const auto& e : r.expositions) warned += MetricSum(e, "combwatch_component_status", positions) == 1.0;
  EXPECT_GT(warned, 0) << r.expositions.size() << " scrapes";
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_component_status", positions), 0.0);
  EXPECT_EQ(RecordedFrames(r.state / "scans/busoff"), 24u);
  // can.log holds the five error frames, by class.
  std::ifstream can_log(r.state / "scans/busoff/can.log");
  std::map<std::string, int> classes;
  for (std::string line; std::getline(can_log, line);) {
    auto f = ParseCandumpLine(line);
    ASSERT_TRUE(f.ok()) << line;
    ASSERT_TRUE(f->error) << line;
    ++classes[CanErrorClasses(f->id).front()];
  }
  EXPECT_EQ(classes, (std::map<std::string, int>{{"bus_off", 1}, {"protocol", 3}, {"restarted", 1}}));
  auto d = DiagnosisOf(r, "busoff");
  ASSERT_TRUE(d);
  EXPECT_EQ(d->summary.frames, 24u);
}

// A live GigE Vision camera (the loopback fake) killed mid-scan and started
// again, with recorded gantry motion re-timed onto the wall clock: the daemon
// sees control lost, reopens with backoff, and the scan goes on to complete
// with frames from before the kill and after the return.
TEST(DaemonFaults, GigECameraKilledMidScanIsReopenedAndTheScanCompletes) {
  if (!fs::exists(testing::kFakeGvCamera))
    GTEST_SKIP() << testing::kFakeGvCamera << " is absent (Debian package aravis-tools)";
  testing::LoopbackLock lock;
  const fs::path work = testing::TempDir("faults_gige");
  const fs::path scan = SmallScan(work / "scan", "gige", 69);  // 11 s of gantry motion
  auto fake = std::make_unique<testing::FakeGvCamera>("127.0.0.1");
  ASSERT_TRUE(fake->started());
  const auto until = std::chrono::steady_clock::now() + 10s;
  while (!testing::FakeGvCameraListening() && std::chrono::steady_clock::now() < until) std::this_thread::sleep_for(20ms);
  const fs::path config = ConfigFile(work, "[camera]\ndriver = \"aravis\"\ndevice_id = \"127.0.0.1\"\n"
                                          "region = [0, 0, 256, 128]\nexposure_us = 2000.0\npacket_size = 1400\n"
                                          "[positions]\ndriver = \"replay\"\n"
                                          "[replay]\nscans = [\"" + scan.string() + "\"]\nspeed = 0.5\n"
                                          "[scan]\nimage_size = [256, 128]\n");
  // Kill the camera once the scan (of 22 s) has recorded ten of its frames
  // (at least five on each side of the outage are checked below), start it
  // again a second later.
  std::thread chaos([&] {
    const auto deadline = std::chrono::steady_clock::now() + 60s;
    while (testing::FrameRows(work / "state/scans/gige.partial").size() < 10 &&
           std::chrono::steady_clock::now() < deadline)
      std::this_thread::sleep_for(50ms);
    fake->Kill();
    std::this_thread::sleep_for(1s);
    fake = std::make_unique<testing::FakeGvCamera>("127.0.0.1");
  });
  const DaemonRun r = Replay(work, {}, "", {"--config", config.string()});
  chaos.join();
  ASSERT_EQ(r.exit_code, 0) << r.log;
  EXPECT_GE(MetricSum(r.exposition, "combwatch_camera_reconnects_total"), 1.0) << r.exposition;
  EXPECT_NE(r.log.find("aravis lost"), std::string::npos) << r.log;
  EXPECT_EQ(MetricSum(r.exposition, "combwatch_scans_total", "outcome=\"complete\""), 1.0) << r.log;
  auto recorded = LoadScan(r.state / "scans/gige");
  ASSERT_TRUE(recorded.ok()) << r.log;
  // The outage is the longest gap between frames, with frames on both sides.
  const auto& frames = recorded->frames;
  ASSERT_GT(frames.size(), 20u);
  size_t gap_at = 1;
  for (size_t k = 1; k < frames.size(); ++k)
    if (frames[k].timestamp_ns - frames[k - 1].timestamp_ns > frames[gap_at].timestamp_ns - frames[gap_at - 1].timestamp_ns)
      gap_at = k;
  const double gap_s = double(frames[gap_at].timestamp_ns - frames[gap_at - 1].timestamp_ns) * 1e-9;
  std::printf("camera outage: %.2f s without frames; %zu frames before, %zu after\n", gap_s, gap_at,
              frames.size() - gap_at);
  EXPECT_GT(gap_s, 0.9);  // the camera was away for a second at least
  EXPECT_GE(gap_at, 5u);
  EXPECT_GE(frames.size() - gap_at, 5u);
  // The live frames fall between the re-timed reports: they are positioned.
  auto d = DiagnosisOf(r, "gige");
  ASSERT_TRUE(d);
  EXPECT_GT(d->summary.positioned_frames, frames.size() / 2);
}

}  // namespace
}  // namespace combwatch
