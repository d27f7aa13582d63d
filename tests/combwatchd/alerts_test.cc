// The shipped alert rules against a real Prometheus (Debian's `prometheus`,
// 1 s scrape and rule evaluation) scraping real combwatchd processes that
// replay sim scans:
//   healthy  a clean scan, [labels] set                 -> no alert at all
//   unlabelled odometry 2 % long on 128 px steps, no [labels]
//                                                       -> drift critical + correction warning,
//                                                          labelled with the scan's robot / side
//   tuned    the same scan, [labels] set, drift levels raised to 2 / 5 px in the config
//                                                       -> drift warning + correction warning;
//            then the raise is taken out of the file and SIGHUP -> drift critical
//   blurred  focus lost (every pair fails), [labels] set -> registration critical
// Exactly these alerts are pending or firing, each with its severity and the
// daemon's robot and side; CombwatchNoScanYet is never among them after the
// scans completed; the history's verdict of each scan agrees. Skips (with the
// reason) only when the prometheus binary is missing.
#include <signal.h>

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <thread>
#include <vector>

#include "diagnostics/history/history.h"
#include "tests/combwatchd/daemon_support.h"
#include "tests/support/http_client.h"
#include "tests/support/process.h"
#include "tests/support/prometheus_server.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch {
namespace {

using namespace std::chrono_literals;
using testing::Bin;

// One expected alert: name, severity, robot, side.
using AlertKey = std::tuple<std::string, std::string, std::string, std::string>;

struct Scenario {
  std::string name;
  std::vector<std::string> sim_args;   // beyond --preset small
  std::string config;                  // the TOML beside [daemon]
  int port = 0;
  pid_t pid = -1;
  fs::path dir = {};
};

bool Sim(const fs::path& out, const std::vector<std::string>& extra) {
  std::vector<std::string> args = {Bin("combwatch"), "sim", "--preset", "small", "--out", out.string(), "-q",
                                   "--threads", "2"};
  args.insert(args.end(), extra.begin(), extra.end());
  const auto rc = testing::WaitExit(testing::Spawn(args), 120s);
  EXPECT_EQ(rc, std::optional<int>(0)) << "combwatch sim " << out;
  return rc == std::optional<int>(0);
}

// Every pending or firing combwatch alert, keyed by name, severity, robot, side.
std::set<AlertKey> AlertSet(testing::PrometheusServer& prom, std::string* detail = nullptr) {
  auto alerts = prom.Alerts();
  EXPECT_TRUE(alerts.ok()) << (alerts.ok() ? "" : alerts.error().message);
  std::set<AlertKey> out;
  if (!alerts.ok()) return out;
  for (const auto& a : *alerts) {
    auto get = [&](const char* k) { return a.labels.count(k) ? a.labels.at(k) : std::string("<none>"); };
    out.insert({get("alertname"), get("severity"), get("robot"), get("side")});
    if (detail) *detail += get("alertname") + " " + a.state + " " + get("instance") + ": " + a.annotations.at("summary") + "\n";
  }
  return out;
}

// prometheus_rule_group_iterations_total of the server itself: the number of
// rule evaluations so far, to wait for evaluations instead of sleeping.
double RuleIterations(int prom_port) {
  auto r = testing::HttpRequest("127.0.0.1", prom_port, "GET", "/metrics");
  if (!r.ok()) return -1;
  const auto v = testing::MetricSum(r->body, "prometheus_rule_group_iterations_total");
  return v.value_or(-1);
}

// Waits until the alert set equals `want` (or the timeout passes), then for
// three more rule evaluations, and returns the set seen after them.
std::set<AlertKey> SettledAlerts(testing::PrometheusServer& prom, const std::set<AlertKey>& want,
                                 std::chrono::seconds timeout) {
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  while (AlertSet(prom) != want && std::chrono::steady_clock::now() < deadline) std::this_thread::sleep_for(200ms);
  const double start = RuleIterations(prom.port());
  while (RuleIterations(prom.port()) < start + 3 && std::chrono::steady_clock::now() < deadline + 30s) {
    std::this_thread::sleep_for(200ms);
  }
  return AlertSet(prom);
}

std::string Describe(const std::set<AlertKey>& s) {
  std::string out;
  for (const auto& [name, severity, robot, side] : s) out += name + "{" + severity + "," + robot + "," + side + "} ";
  return out.empty() ? "(none)" : out;
}

TEST(Alerts, ShippedRulesAgreeWithTheDaemonInARealPrometheus) {
  if (!testing::PrometheusServer::Available()) GTEST_SKIP() << "prometheus is not installed (Debian package prometheus)";
  const fs::path work = testing::TempDir("alerts_e2e");
  // Free space on this machine must not decide the test: storage levels at 0.
  const std::string storage = "storage_free_gb_warn = 0.0\nstorage_free_gb_error = 0.0\n";
  std::vector<Scenario> scenarios = {
      {"healthy", {"--scale-error-x", "0.0005", "--scale-error-y", "0.0005", "--seed", "3"},
       "[labels]\nrobot = \"hive-a\"\nside = \"left\"\n[health]\n" + storage},
      {"unlabelled", {"--overlap-x", "0.8", "--scale-error-x", "0.02", "--seed", "4", "--robot", "drift-robot", "--side", "B"},
       "[health]\n" + storage},
      {"tuned", {"--overlap-x", "0.8", "--scale-error-x", "0.02", "--seed", "4", "--robot", "drift-robot", "--side", "B"},
       "[labels]\nrobot = \"hive-c\"\nside = \"right\"\n[health]\n" + storage +
           "drift_px_per_step_warn = 2.0\ndrift_px_per_step_error = 5.0\n"},
      {"blurred", {"--blur", "10", "--noise", "8", "--seed", "5"},
       "[labels]\nrobot = \"hive-d\"\nside = \"left\"\n[health]\n" + storage},
  };
  for (Scenario& s : scenarios) {
    s.dir = work / s.name;
    fs::create_directories(s.dir);
    s.sim_args.insert(s.sim_args.end(), {"--scan-id", "scan-" + s.name});  // told apart by the report links
    ASSERT_TRUE(Sim(s.dir / "scan", s.sim_args));
    s.port = testing::FreeLoopbackPort();
    std::ofstream(s.dir / "combwatchd.toml") << s.config;
  }

  testing::PrometheusServerOptions po;
  for (const Scenario& s : scenarios) po.targets.push_back("127.0.0.1:" + std::to_string(s.port));
  po.work_dir = work;
  po.rule_files = {fs::path(COMBWATCH_SOURCE_DIR) / "diagnostics/alerts/combwatch.rules.yml"};
  auto prom = testing::PrometheusServer::Start(po);
  ASSERT_TRUE(prom.ok()) << prom.error().message;
  testing::PrometheusServer& p = **prom;
  // The first scrape attempt (targets applied after the discovery throttle).
  ASSERT_TRUE(p.WaitForQuery("up", 60000).ok());

  for (Scenario& s : scenarios) {
    testing::SpawnOptions so;
    so.output = s.dir / "combwatchd.log";
    s.pid = testing::Spawn({Bin("combwatchd"), "--config", (s.dir / "combwatchd.toml").string(), "--state-dir",
                            (s.dir / "state").string(), "--metrics-bind", "127.0.0.1:" + std::to_string(s.port),
                            "--no-mapping", "--replay", (s.dir / "scan").string()},
                           so);
    ASSERT_GT(s.pid, 0);
  }
  struct Cleanup {
    std::vector<Scenario>& s;
    ~Cleanup() {
      for (Scenario& x : s) {
        if (x.pid > 0) {
          testing::KillGroup(x.pid, SIGTERM);
          testing::WaitExit(x.pid, 30s);
        }
      }
    }
  } cleanup{scenarios};

  // Every daemon completed its scan, as Prometheus sees it.
  for (const Scenario& s : scenarios) {
    auto done = p.WaitForQuery("combwatch_scans_total{outcome=\"complete\",instance=\"127.0.0.1:" +
                                   std::to_string(s.port) + "\"} >= 1",
                               120000);
    ASSERT_TRUE(done.ok() && !done->empty()) << s.name << ": " << testing::ReadFile(s.dir / "combwatchd.log");
  }

  const std::set<AlertKey> want = {
      {"CombwatchOdometryDriftCritical", "critical", "drift-robot", "B"},
      {"CombwatchOdometryCorrection", "warning", "drift-robot", "B"},
      {"CombwatchOdometryDrift", "warning", "hive-c", "right"},
      {"CombwatchOdometryCorrection", "warning", "hive-c", "right"},
      {"CombwatchRegistrationSuccessCritical", "critical", "hive-d", "left"},
  };
  const std::set<AlertKey> got = SettledAlerts(p, want, 60s);
  std::string detail;
  AlertSet(p, &detail);
  EXPECT_EQ(got, want) << "got " << Describe(got) << "\nwant " << Describe(want) << "\n" << detail;
  for (const auto& a : got) EXPECT_NE(std::get<0>(a), "CombwatchNoScanYet");

  // What the alerts say is what the daemon decided: its gauges in Prometheus.
  auto odometry = p.Query("combwatch_component_status{component=\"odometry\",robot=\"drift-robot\"}");
  ASSERT_TRUE(odometry.ok() && odometry->size() == 1u);
  EXPECT_EQ((*odometry)[0].value, 2);
  auto thresholds = p.Query("combwatch_health_threshold{rule=\"odometry_drift\",level=\"error\",robot=\"hive-c\"}");
  ASSERT_TRUE(thresholds.ok() && thresholds->size() == 1u);
  EXPECT_EQ((*thresholds)[0].value, 5);
  // The alert's value is the figure the daemon judged, and the annotation says it.
  {
    auto alerts = p.Alerts();
    ASSERT_TRUE(alerts.ok());
    bool seen = false;
    for (const auto& a : *alerts) {
      if (a.labels.at("alertname") != "CombwatchOdometryDriftCritical") continue;
      seen = true;
      auto value = p.Query("combwatch_health_rule_value{rule=\"odometry_drift\",robot=\"drift-robot\"}");
      ASSERT_TRUE(value.ok() && value->size() == 1u);
      EXPECT_NEAR(a.value, (*value)[0].value, 1e-9);
      EXPECT_GT(a.value, 1.5);
      EXPECT_EQ(a.annotations.at("summary").rfind("drift-robot side B: odometry drifts ", 0), 0u)
          << a.annotations.at("summary");
    }
    EXPECT_TRUE(seen);
  }
  // Every alert on a scan's figures links that scan's report, which the
  // daemon that raised it serves (docs/report.md).
  {
    auto alerts = p.Alerts();
    ASSERT_TRUE(alerts.ok());
    size_t linked = 0;
    for (const auto& a : *alerts) {
      if (!a.annotations.count("report")) continue;
      const std::string url = a.annotations.at("report");
      const std::string prefix = "http://" + a.labels.at("instance") + "/scans/";
      ASSERT_EQ(url.rfind(prefix, 0), 0u) << a.labels.at("alertname") << ": " << url;
      const int port = std::atoi(a.labels.at("instance").substr(a.labels.at("instance").rfind(':') + 1).c_str());
      auto page = testing::HttpRequest("127.0.0.1", port, "GET", url.substr(url.find("/scans/")), "", 5000);
      ASSERT_TRUE(page.ok()) << url;
      EXPECT_EQ(page->status, 200) << url;
      const std::string id = url.substr(prefix.size(), url.size() - prefix.size() - 1);
      EXPECT_NE(page->body.find("\"scan_id\":\"" + id + "\""), std::string::npos) << url;
      // ... and the scan is the one that daemon recorded, not another's.
      for (const Scenario& s : scenarios) {
        if (s.port != port) continue;
        auto db = HistoryDb::Open(s.dir / "state/history.db", {.read_only = true});
        ASSERT_TRUE(db.ok()) << db.error().message;
        auto rows = (*db)->Scans();
        ASSERT_TRUE(rows.ok() && rows->size() == 1u) << s.name;
        EXPECT_EQ((*rows)[0].scan_id, id) << a.labels.at("alertname") << " of " << s.name;
      }
      ++linked;
    }
    EXPECT_EQ(linked, want.size()) << "every alert of `want` is on a scan figure";
  }

  // The history of each daemon holds the same verdict.
  const std::map<std::string, std::string> worst = {
      {"healthy", "OK"}, {"unlabelled", "ERROR"}, {"tuned", "WARN"}, {"blurred", "ERROR"}};
  for (const Scenario& s : scenarios) {
    auto db = HistoryDb::Open(s.dir / "state/history.db", {.read_only = true});
    ASSERT_TRUE(db.ok()) << db.error().message;
    auto rows = (*db)->Scans();
    ASSERT_TRUE(rows.ok() && rows->size() == 1u) << s.name;
    EXPECT_EQ((*rows)[0].worst_health, worst.at(s.name)) << s.name << ": " << (*rows)[0].health;
  }
  {
    auto db = HistoryDb::Open(work / "unlabelled/state/history.db", {.read_only = true});
    ASSERT_TRUE(db.ok());
    const std::string health = (*(*db)->Scans())[0].health;
    EXPECT_NE(health.find("odometry=ERROR(drift x "), std::string::npos) << health;
  }

  // A config change is an alert change: take the raised levels out and reload.
  Scenario& tuned = scenarios[2];
  std::ofstream(tuned.dir / "combwatchd.toml", std::ios::trunc)
      << "[labels]\nrobot = \"hive-c\"\nside = \"right\"\n[health]\n" + storage;
  testing::KillGroup(tuned.pid, SIGHUP);
  std::set<AlertKey> after = want;
  after.erase({"CombwatchOdometryDrift", "warning", "hive-c", "right"});
  after.insert({"CombwatchOdometryDriftCritical", "critical", "hive-c", "right"});
  const std::set<AlertKey> reloaded = SettledAlerts(p, after, 60s);
  EXPECT_EQ(reloaded, after) << "got " << Describe(reloaded) << "\nwant " << Describe(after) << "\n"
                             << testing::ReadFile(tuned.dir / "combwatchd.log");
}

}  // namespace
}  // namespace combwatch
