// `combwatch history`: the trend table and --json from a history database.
#include <gtest/gtest.h>

#include <cstdio>
#include <fstream>

#include "diagnostics/history/history.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

struct Output {
  int status = -1;
  std::string out;
};

Output RunCli(const std::string& args) {
  const std::string cmd = testing::BinaryPath("combwatch").string() + " " + args + " 2>&1";
  Output o;
  FILE* p = popen(cmd.c_str(), "r");
  if (!p) return o;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) o.out.append(buf, n);
  const int rc = pclose(p);
  o.status = WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
  return o;
}

fs::path MakeDb(const fs::path& dir) {
  const fs::path path = dir / "history.sqlite";
  auto db = HistoryDb::Open(path);
  EXPECT_TRUE(db.ok());
  for (int i = 0; i < 3; ++i) {
    Diagnosis d;
    ScanSummary& s = d.summary;
    s.frames = 24;
    s.pairs = 21;
    s.success_ratio = 0.5 + 0.2 * i;
    s.success_ratio_visible = 0.6 + 0.1 * i;
    s.correction_x.median = 0.25;
    s.correction_y.median = 0.5;
    s.forward.drift_px_per_step = {1.5, -0.25};
    s.reverse.drift_px_per_step = {-0.75, 0.125};
    s.affine_deviation.median = 0.0123;
    s.affine_deviation.count = 10;  // pairs that measured it (none: "-")
    ScanRecord r;
    r.scan_id = "scan-" + std::to_string(i);
    r.robot = i == 2 ? "r2" : "r1";
    r.side = "A";
    r.end_ns = (1'765'000'000LL + 3600LL * i) * 1'000'000'000LL;
    r.start_ns = r.end_ns - 600'000'000'000LL;
    r.frames = 24;
    r.worst_health = i == 0 ? "WARN" : "OK";
    EXPECT_TRUE((*db)->RecordScan(r, &d).ok());
  }
  ScanRecord failed;
  failed.scan_id = "scan-failed";
  failed.robot = "r1";
  failed.side = "B";
  failed.end_ns = 1'765'100'000LL * 1'000'000'000LL;
  failed.outcome = ScanOutcome::kFailed;
  EXPECT_TRUE((*db)->RecordScan(failed).ok());
  EXPECT_TRUE((*db)->EnqueueJob("scan-1", "local", "/out", 1).ok());
  return path;
}

TEST(HistoryCli, PrintsTheTrendTable) {
  const fs::path db = MakeDb(testing::TempDir("history-cli"));
  const Output o = RunCli("history --db " + db.string());
  ASSERT_EQ(o.status, 0) << o.out;
  EXPECT_NE(o.out.find("date (UTC)"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("2025-12-06 05:46  scan-0"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("50.0%   60.0%"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("0.25/0.50"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("+1.50/-0.25"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("-0.75/+0.12"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("0.0123 WARN"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("pending"), std::string::npos) << o.out;
  EXPECT_NE(o.out.find("scan-failed"), std::string::npos) << o.out;
}

TEST(HistoryCli, JsonLastAndRobotFilter) {
  const fs::path db = MakeDb(testing::TempDir("history-cli-json"));
  const Output o = RunCli("history --db " + db.string() + " --robot r1 --last 2 --json");
  ASSERT_EQ(o.status, 0) << o.out;
  const nlohmann::json j = nlohmann::json::parse(o.out, nullptr, false);
  ASSERT_TRUE(j.is_array()) << o.out;
  ASSERT_EQ(j.size(), 2u);
  EXPECT_EQ(j[0]["scan_id"], "scan-1");
  EXPECT_EQ(j[0]["mapping"], "pending");
  EXPECT_DOUBLE_EQ(j[0]["success_ratio"].get<double>(), 0.7);
  EXPECT_EQ(j[1]["scan_id"], "scan-failed");
  EXPECT_EQ(j[1]["outcome"], "failed");
  EXPECT_FALSE(j[1].contains("success_ratio"));
}

TEST(HistoryCli, MissingDatabaseFailsWithItsPath) {
  const fs::path dir = testing::TempDir("history-cli-missing");
  const Output o = RunCli("history --db " + (dir / "nope.sqlite").string());
  EXPECT_EQ(o.status, 1);
  EXPECT_NE(o.out.find("nope.sqlite: no history database there"), std::string::npos) << o.out;
  EXPECT_FALSE(fs::exists(dir / "nope.sqlite"));
}

}  // namespace
}  // namespace combwatch
