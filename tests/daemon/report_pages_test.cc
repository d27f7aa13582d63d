// ReportPages, the daemon's /scans/ tree, without a daemon: a reports folder
// in a temporary directory and a history given as rows.
#include "daemon/lifecycle/report_pages.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>

#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

namespace fs = std::filesystem;

ScanRecord Row(const std::string& id, int64_t end_s, const std::string& worst, const std::string& robot = "r1") {
  ScanRecord r;
  r.scan_id = id;
  r.robot = robot;
  r.side = "A";
  r.end_ns = end_s * 1'000'000'000;
  r.frames = 24;
  r.has_summary = true;
  r.summary.success_ratio = 0.955;
  r.summary.correction_norm.median = 0.83;
  r.worst_health = worst;
  r.health = "registration=" + worst;
  return r;
}

struct Reports {
  fs::path root;
  std::vector<ScanRecord> rows;
  ReportPages pages{root, [this] { return rows; }};
  explicit Reports(const std::string& name) : root(testing::TempDir(name)) {}
  void Add(const std::string& id) {
    fs::create_directories(root / id);
    std::ofstream(root / id / "index.html") << "report " << id;
  }
};

TEST(ReportPages, IndexListsReportsNewestFirstWithTheHistorysVerdict) {
  Reports r("report_pages_index");
  r.Add("scan-b");
  r.Add("scan-a");
  r.Add("scan-c");
  fs::create_directories(r.root / "no-report");  // a scan whose page was never written
  fs::create_directories(r.root / ".staging");
  std::ofstream(r.root / ".staging/index.html") << "x";
  r.rows = {Row("scan-a", 1000, "OK"), Row("scan-b", 3000, "ERROR"), Row("scan-c", 2000, "WARN")};
  const HttpPage page = r.pages("/scans/");
  EXPECT_EQ(page.status, 200);
  EXPECT_EQ(page.content_type, "text/html; charset=utf-8");
  const std::string& html = page.body;
  const size_t b = html.find("data-scan=\"scan-b\""), c = html.find("data-scan=\"scan-c\""),
               a = html.find("data-scan=\"scan-a\"");
  ASSERT_NE(a, std::string::npos);
  ASSERT_NE(b, std::string::npos);
  ASSERT_NE(c, std::string::npos);
  EXPECT_LT(b, c);
  EXPECT_LT(c, a);
  EXPECT_EQ(html.find("no-report"), std::string::npos);
  EXPECT_EQ(html.find("staging"), std::string::npos);
  const std::string row_b = html.substr(b, html.find("</tr>", b) - b);
  EXPECT_NE(row_b.find(">ERROR</td>"), std::string::npos) << row_b;
  EXPECT_NE(row_b.find("95.5 %"), std::string::npos) << row_b;
  EXPECT_NE(row_b.find("1970-01-01 00:50:00"), std::string::npos) << row_b;
  EXPECT_NE(html.find("data-total=\"3\""), std::string::npos);
}

TEST(ReportPages, AReportTheHistoryDoesNotKnowIsListedByItsFileTime) {
  Reports r("report_pages_nohistory");
  r.Add("orphan");
  const std::string html = r.pages("/scans/").body;
  const size_t at = html.find("data-scan=\"orphan\"");
  ASSERT_NE(at, std::string::npos);
  EXPECT_NE(html.find(">not recorded</td>", at), std::string::npos);
}

// The scan a dashboard showed at a moment is the newest one published
// (diagnostics.json written, the gauges set) by then, not the newest one
// recorded: "second" ended at 1990 s but was published at 2000 s.
TEST(ReportPages, AtRedirectsToTheScanADashboardShowedThen) {
  Reports r("report_pages_at");
  auto publish = [&](const std::string& id, int64_t at_s) {
    r.Add(id);
    const fs::path file = r.root / id / "diagnostics.json";
    std::ofstream(file) << "{}";
    fs::last_write_time(file, std::chrono::file_clock::from_sys(std::chrono::sys_seconds(std::chrono::seconds(at_s))));
  };
  publish("first", 1000);
  publish("second", 2000);
  publish("other-robot", 2500);  // one daemon, one robot: a replayed scan of another counts
  r.rows = {Row("first", 990, "OK"), Row("second", 1990, "OK"), Row("other-robot", 2490, "OK", "r2")};
  auto at = [&](const std::string& query) { return r.pages("/scans/?" + query); };
  EXPECT_EQ(at("at=1500000").status, 302);
  EXPECT_EQ(at("at=1500000").location, "/scans/first/");
  EXPECT_EQ(at("at=1995000").location, "/scans/first/") << "recorded, not yet published";
  EXPECT_EQ(at("at=2000000").location, "/scans/second/") << "published at that very moment";
  EXPECT_EQ(at("at=2600000").location, "/scans/other-robot/");
  EXPECT_EQ(at("x=1&at=2600000").location, "/scans/other-robot/") << "in any order";
  EXPECT_EQ(at("at=999999").status, 404) << "before the first scan";
  EXPECT_EQ(at("at=soon").status, 400);
  EXPECT_EQ(at("at=").status, 400);
  EXPECT_EQ(at("x=1").status, 200) << "no at: the index";
}

TEST(ReportPages, FilesOfAReportAndNothingOutside) {
  Reports r("report_pages_files");
  r.Add("s1");
  std::ofstream(r.root / "s1/diagnostics.json") << "{}";
  std::ofstream(r.root / "../secret.txt") << "secret";
  fs::create_symlink("../../secret.txt", r.root / "s1/link.txt");
  ASSERT_EQ(testing::ReadFile(r.root / "s1/link.txt"), "secret");
  EXPECT_EQ(r.pages("/scans").status, 301);
  EXPECT_EQ(r.pages("/scans").location, "/scans/");
  EXPECT_EQ(r.pages("/scans/s1").status, 301);
  EXPECT_EQ(r.pages("/scans/s1").location, "/scans/s1/");
  const HttpPage page = r.pages("/scans/s1/");
  EXPECT_EQ(page.status, 200);
  EXPECT_EQ(page.file, fs::canonical(r.root / "s1/index.html"));
  EXPECT_EQ(r.pages("/scans/s1/diagnostics.json").content_type, "application/json");
  fs::create_directories(r.root / "../outside");
  std::ofstream(r.root / "../outside/index.html") << "outside";
  fs::create_symlink(fs::absolute(r.root / "../outside"), r.root / "away");
  for (const char* t : {"/scans/away", "/scans/away/", "/scans/../secret.txt", "/scans/s1/../../secret.txt", "/scans/%2e%2e/secret.txt",
                        "/scans/s1/link.txt", "/scans/s1/%zz", "/scans/none/", "/scans/s1/.hidden"}) {
    const HttpPage refused = r.pages(t);
    EXPECT_EQ(refused.status, 404) << t;
    EXPECT_TRUE(refused.file.empty()) << t;
  }
}

// /maps/: the map folders with a viewer, the fused maps first; a folder
// still being written is neither listed nor served; nothing outside.
TEST(MapPages, IndexAndFilesOfTheMapsAndNothingInProgress) {
  const fs::path root = testing::TempDir("map_pages");
  auto add = [&](const std::string& id) {
    fs::create_directories(root / id);
    std::ofstream(root / id / "index.html") << "viewer " << id;
    std::ofstream(root / id / "poses.csv") << "frame\n";
  };
  add("scan-1");
  add("fused-r1-A");
  add("scan-2");
  add("scan-3.partial");
  add("fused-r1-A.old");
  fs::create_directories(root / "no-viewer");  // a map written with --no-mosaic
  const MapPages pages(root);
  const HttpPage index = pages("/maps/");
  ASSERT_EQ(index.status, 200);
  const std::string& html = index.body;
  const size_t fused = html.find("data-map=\"fused-r1-A\""), s1 = html.find("data-map=\"scan-1\""),
               s2 = html.find("data-map=\"scan-2\"");
  ASSERT_NE(fused, std::string::npos) << html;
  ASSERT_NE(s1, std::string::npos) << html;
  ASSERT_NE(s2, std::string::npos) << html;
  EXPECT_LT(fused, s1);
  EXPECT_LT(fused, s2);
  EXPECT_NE(html.find("data-total=\"3\""), std::string::npos) << html;
  for (const char* hidden : {"scan-3.partial", "fused-r1-A.old", "no-viewer"}) EXPECT_EQ(html.find(hidden), std::string::npos) << hidden;
  EXPECT_EQ(pages("/maps").location, "/maps/");
  EXPECT_EQ(pages("/maps/scan-1").location, "/maps/scan-1/");
  EXPECT_EQ(pages("/maps/fused-r1-A/").file, fs::canonical(root / "fused-r1-A/index.html"));
  EXPECT_EQ(pages("/maps/scan-2/poses.csv").file, fs::canonical(root / "scan-2/poses.csv"));
  std::ofstream(root / "../secret.txt") << "secret";
  for (const char* t : {"/maps/scan-3.partial/", "/maps/scan-3.partial/index.html", "/maps/scan-3%2epartial/index.html",
                        "/maps/fused-r1-A.old/index.html", "/maps/../secret.txt", "/maps/%2e%2e/secret.txt", "/mapsx",
                        "/maps/none/"}) {
    const HttpPage refused = pages(t);
    EXPECT_EQ(refused.status, 404) << t;
    EXPECT_TRUE(refused.file.empty()) << t;
  }
  EXPECT_EQ(MapLink("fused-r1-A"), "/maps/fused-r1-A/");
  EXPECT_EQ(MapLink("a b"), "/maps/a%20b/");
}

}  // namespace
}  // namespace combwatch
