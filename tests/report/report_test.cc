// The scan report (diagnostics/report): its odometry fits on data with known
// errors, and its page as an operator opens it, in Debian's headless
// Chromium: no console message, no failed request, a picture that is not
// blank, and the numbers in its tables equal diagnostics.json (read back from
// the DOM, not from the generator). Skips the page test without chromium.
#include "diagnostics/report/report.h"

#include <sys/wait.h>

#include <cmath>
#include <cstdlib>
#include <fstream>
#include <regex>
#include <set>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "diagnostics/history/history.h"
#include "sim/sim.h"
#include "tests/support/headless_chromium.h"
#include "tests/support/page_server.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;
using testing::RunCombwatch;
using testing::ReadFile;

PairDiagnosis Pair(int i, int direction, double step, double correction_x, double correction_y, bool success = true) {
  PairDiagnosis p;
  p.i = i;
  p.j = i + 1;
  p.direction = direction;
  p.T_odometry = Affine2::Translation(step, 0.3 * ((i % 3) - 1));
  p.correction_px = {correction_x, correction_y};
  p.success = success;
  return p;
}

// A gantry whose reported x step is 0.5 % long forwards and 0.3 % long in
// reverse: the fit gives each direction and their mean, and cannot tell y.
TEST(ReportFit, ScaleErrorPerDirectionFromTheCorrections) {
  Diagnosis d;
  for (int k = 0; k < 20; ++k) {
    const bool fwd = k < 12;
    const double step = fwd ? 160.0 + (k % 3) : -(158.0 + (k % 2));
    const double e = fwd ? 0.005 : 0.003;
    const double noise = 0.02 * std::sin(7.0 * k);
    d.pairs.push_back(Pair(k, fwd ? 1 : -1, step, step * (1.0 / (1.0 + e) - 1.0) + noise, noise));
  }
  d.pairs.push_back(Pair(30, 1, 160, 25.0, 0, /*success=*/false));  // declined: left out
  const auto fit = FitDrift(d, {32.0, 18.0});
  EXPECT_EQ(fit[0].pairs, 20u);
  EXPECT_NEAR(fit[0].forward, 0.005, 2e-4);
  EXPECT_NEAR(fit[0].reverse, 0.003, 2e-4);
  EXPECT_GT(fit[0].scale_error, 0.003);
  EXPECT_LT(fit[0].scale_error, 0.005);
  EXPECT_LT(fit[0].scale_error_sd, 5e-4);
  EXPECT_TRUE(std::isnan(fit[1].scale_error)) << "a row's y step is noise: no scale error can be told";
  EXPECT_EQ(fit[1].pairs, 20u);
}

// Backlash from a map: the simulator's gantry lags by its backlash between
// forward and reverse rows; with the truth as the map the fit finds it.
TEST(ReportFit, BacklashBetweenRowsFromAMap) {
  const fs::path dir = testing::TempDir("report-backlash") / "scan";
  auto o = sim::SimOptions::Preset("small");
  ASSERT_TRUE(o.ok());
  ASSERT_TRUE(sim::WriteSimScan(*o, dir, 2).ok());
  auto scan = LoadScan(dir);
  ASSERT_TRUE(scan.ok());
  ASSERT_TRUE(scan->has_truth);
  std::vector<std::optional<Affine2>> truth(scan->truth.begin(), scan->truth.end());
  const BacklashFit b = FitBacklash(*scan, truth, 0.3);
  ASSERT_TRUE(b.measured);
  const double expected_px = o->odometry.backlash_mm * scan->meta.mm_to_px[0];
  EXPECT_NEAR(std::abs(b.backlash_px), expected_px, std::max(0.3, 3 * b.backlash_sd_px))
      << "backlash " << b.backlash_px << " +- " << b.backlash_sd_px << " px, simulated " << expected_px;
  EXPECT_FALSE(FitBacklash(*scan, {}, 0.3).measured) << "no map, no backlash";
}

// Every <tr> of table `id` in a dumped DOM, each as its attributes and its
// cells' data-v values (or text where a cell has none).
struct Row {
  std::map<std::string, std::string> attrs;
  std::vector<std::string> cells;
};
std::vector<Row> TableRows(const std::string& dom, const std::string& id) {
  std::vector<Row> rows;
  const size_t start = dom.find("<table id=\"" + id + "\"");
  if (start == std::string::npos) return rows;
  const size_t end = dom.find("</table>", start);
  const size_t tbody = dom.find("<tbody>", start);
  if (tbody == std::string::npos || tbody > end) return rows;
  const std::string body = dom.substr(tbody, end - tbody);
  static const std::regex tr("<tr([^>]*)>(.*?)</tr>"), attr("([a-z-]+)=\"([^\"]*)\""),
      td("<td([^>]*)>(.*?)</td>"), datav("data-v=\"([^\"]*)\"");
  for (auto m = std::sregex_iterator(body.begin(), body.end(), tr); m != std::sregex_iterator(); ++m) {
    Row r;
    const std::string a = (*m)[1].str(), inner = (*m)[2].str();
    for (auto x = std::sregex_iterator(a.begin(), a.end(), attr); x != std::sregex_iterator(); ++x)
      r.attrs[(*x)[1].str()] = (*x)[2].str();
    for (auto c = std::sregex_iterator(inner.begin(), inner.end(), td); c != std::sregex_iterator(); ++c) {
      std::smatch v;
      const std::string cell_attrs = (*c)[1].str();
      r.cells.push_back(std::regex_search(cell_attrs, v, datav) ? v[1].str() : (*c)[2].str());
    }
    rows.push_back(std::move(r));
  }
  return rows;
}

TEST(ReportPage, ShowsTheDiagnosisInHeadlessChromium) {
  const auto chromium = testing::Chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const fs::path dir = testing::TempDir("report-page");
  const fs::path scan_dir = dir / "scan", diag = dir / "diag", out = dir / "report";
  ASSERT_EQ(RunCombwatch("sim --preset small --seed 5 --quiet --scan-id page --out " + scan_dir.string()), 0);
  ASSERT_EQ(RunCombwatch("diagnose " + scan_dir.string() + " --out " + diag.string() + " --quiet"), 0);
  const nlohmann::json diagnosis = nlohmann::json::parse(ReadFile(diag / "diagnostics.json"));

  // A history with two earlier scans of the same robot and side, one of
  // another robot, and this one with the daemon's verdict.
  auto scan = LoadScan(scan_dir);
  ASSERT_TRUE(scan.ok());
  auto parsed = DiagnosisFromJson(diagnosis);
  ASSERT_TRUE(parsed.ok());
  {
    auto db = HistoryDb::Open(dir / "history.db", {});
    ASSERT_TRUE(db.ok()) << db.error().message;
    const int64_t end_ns = scan->frames.back().timestamp_ns;
    for (int k = 0; k < 4; ++k) {
      ScanRecord r;
      r.scan_id = k == 3 ? "page" : "earlier-" + std::to_string(k);
      r.robot = k == 2 ? "other-robot" : scan->meta.robot;
      r.side = scan->meta.side;
      r.end_ns = end_ns - int64_t(3 - k) * 3600'000'000'000;
      r.start_ns = r.end_ns - 600'000'000'000;
      r.frames = 24;
      r.health = k == 3 ? "registration=OK odometry=WARN(drift)" : "";
      r.worst_health = k == 3 ? "WARN" : "OK";
      Diagnosis d = *parsed;
      d.scan_id = r.scan_id;
      d.summary.success_ratio = 0.5 + 0.1 * k;
      d.summary.visible_pairs = 0;
      ASSERT_TRUE((*db)->RecordScan(r, &d).ok());
    }
  }
  ASSERT_EQ(RunCombwatch("report " + scan_dir.string() + " " + diag.string() + " --history " +
                         (dir / "history.db").string() + " --out " + out.string()),
            0);
  ASSERT_TRUE(fs::exists(out / "index.html"));
  ASSERT_TRUE(fs::exists(out / "uplot" / "uPlot.iife.min.js"));
  EXPECT_EQ(nlohmann::json::parse(ReadFile(out / "diagnostics.json")), diagnosis) << "the linked copy is the one drawn";

  auto server = testing::PageServer::Start(out);
  ASSERT_TRUE(server.ok()) << server.error().message;
  const std::string url = (*server)->url() + "index.html";
  const fs::path artifacts = fs::path(COMBWATCH_BINARY_DIR) / "test-artifacts";
  fs::create_directories(artifacts);
  testing::HeadlessChromium browser{*chromium, dir / "profile", artifacts / "report-page-chromium.log"};
  fs::remove(browser.log);
  ASSERT_EQ(browser.Run("--dump-dom", url, dir / "dom.html"), 0) << ReadFile(browser.log);
  const std::string dom = ReadFile(dir / "dom.html");

  // The script ran to its end without an error and drew every plot.
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-ready"), "1") << dom.substr(0, 2000);
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-errors"), "0");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-plots"), "7")
      << "2 drift, 2 affine, 2 histograms, the trend";

  // Every adjacent pair of diagnostics.json, in order, with its figures.
  std::vector<nlohmann::json> adjacent;
  for (const auto& p : diagnosis["pairs"])
    if (p["kind"] == "intra" && p["step"] == 1) adjacent.push_back(p);
  const auto pairs = TableRows(dom, "pairs");
  ASSERT_EQ(pairs.size(), adjacent.size());
  ASSERT_GT(pairs.size(), 10u);
  size_t failures = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    const nlohmann::json& p = adjacent[k];
    const Row& r = pairs[k];
    EXPECT_EQ(r.attrs.at("data-i"), std::to_string(p["i"].get<int>()));
    EXPECT_EQ(r.attrs.at("data-j"), std::to_string(p["j"].get<int>()));
    EXPECT_EQ(r.attrs.at("data-success"), p["success"].get<bool>() ? "1" : "0");
    ASSERT_GE(r.cells.size(), 9u);
    EXPECT_DOUBLE_EQ(std::stod(r.cells[5]), p["correction_px"][0].get<double>()) << k;
    EXPECT_DOUBLE_EQ(std::stod(r.cells[6]), p["correction_px"][1].get<double>()) << k;
    EXPECT_DOUBLE_EQ(std::stod(r.cells[8]), p["e_grad"].get<double>()) << k;
    failures += !p["success"].get<bool>();
  }
  EXPECT_EQ(TableRows(dom, "failures").size(), failures);
  // The summary figures and the direction drifts.
  const auto summary = TableRows(dom, "summary");
  ASSERT_FALSE(summary.empty());
  EXPECT_DOUBLE_EQ(std::stod(summary[0].cells[1]),
                   diagnosis["summary"]["correction_px"]["norm"]["median"].get<double>());
  const auto directions = TableRows(dom, "directions");
  ASSERT_EQ(directions.size(), 2u);
  EXPECT_DOUBLE_EQ(std::stod(directions[0].cells[3]),
                   diagnosis["summary"]["by_direction"]["forward"]["drift_px_per_step"][0].get<double>());
  // The scale error the fit found: the simulated 0.4 % within its spread.
  const auto fit = TableRows(dom, "drift-fit");
  ASSERT_EQ(fit.size(), 2u);
  EXPECT_NEAR(std::stod(fit[0].cells[1]), 0.4, 0.2) << "percent";
  // The verdict, and the history's: the trend holds this robot's three scans, this one marked.
  const auto health = TableRows(dom, "health");
  ASSERT_EQ(health.size(), 5u);
  std::set<std::string> rules;
  for (const Row& r : health) rules.insert(r.attrs.at("data-rule"));
  EXPECT_EQ(rules, (std::set<std::string>{"registration_success", "odometry_drift", "odometry_correction",
                                          "mount_affine", "scan_pairs"}));
  EXPECT_NE(dom.find("the daemon recorded: registration=OK odometry=WARN(drift)"), std::string::npos);
  const auto trend = TableRows(dom, "trend");
  ASSERT_EQ(trend.size(), 3u);
  EXPECT_EQ(trend[2].attrs.at("data-scan"), "page");
  EXPECT_EQ(trend[2].attrs.at("data-this"), "1");
  EXPECT_DOUBLE_EQ(std::stod(trend[0].cells[2]), 0.5);

  // A screenshot: the comb is drawn, not a blank canvas.
  const fs::path shot = artifacts / "report-page.png";
  fs::remove(shot);
  ASSERT_EQ(browser.Run("--window-size=1280,1400 --screenshot=" + shot.string(), url, dir / "shot.txt"), 0);
  const cv::Mat image = cv::imread(shot.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << shot;
  cv::Scalar mean, stddev;
  cv::meanStdDev(image(cv::Rect(40, 450, 1000, 400)), mean, stddev);
  EXPECT_GT(stddev[0], 10.0) << shot << " looks blank";
  (*server)->Stop();

  // Only the page and its two uPlot files were asked for, all found; the
  // browser logged nothing.
  EXPECT_EQ((*server)->TargetsWithStatus(),
            (std::set<std::string>{"/index.html 200", "/uplot/uPlot.iife.min.js 200", "/uplot/uPlot.min.css 200"}));
  const auto console = testing::ConsoleLines(browser.log);
  EXPECT_TRUE(console.empty()) << console.size() << " console lines, first: " << console.front();
}

// A dirty patch of glass over part of two rows: the pairs the page marks as
// not accepted are the pairs of the blurred frames, clustered there.
TEST(ReportPage, ADirtyPatchShowsAsItsFailedPairs) {
  const auto chromium = testing::Chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const fs::path dir = testing::TempDir("report-dirty");
  auto o = sim::SimOptions::Preset("small");
  ASSERT_TRUE(o.ok());
  o->seed = 9;
  o->scan_id = "dirty";
  o->lighting.dirty_patch_mm = std::array<double, 4>{20, -5, 60, 20};
  ASSERT_TRUE(sim::WriteSimScan(*o, dir / "scan", 2).ok());
  const sim::SimScan sim(*o);
  std::set<int> blurred;
  for (size_t k = 0; k < sim.frame_count(); ++k)
    if (sim.InDirtyPatch(k)) blurred.insert(int(k));
  ASSERT_GE(blurred.size(), 6u);
  ASSERT_LE(blurred.size(), 12u);
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --out " + (dir / "diag").string() + " --quiet"), 0);
  ASSERT_EQ(RunCombwatch("report " + (dir / "scan").string() + " " + (dir / "diag").string() + " --out " +
                   (dir / "report").string()),
            0);
  testing::HeadlessChromium browser{*chromium, dir / "profile", dir / "chromium.log"};
  ASSERT_EQ(browser.Run("--dump-dom", "file://" + (dir / "report" / "index.html").string(), dir / "dom.html"), 0);
  const std::string dom = ReadFile(dir / "dom.html");
  ASSERT_EQ(testing::ElementAttribute(dom, "status", "data-errors"), "0");
  std::set<std::pair<int, int>> marked, both_blurred;
  for (const Row& r : TableRows(dom, "failures"))
    marked.insert({std::stoi(r.attrs.at("data-i")), std::stoi(r.attrs.at("data-j"))});
  for (const Row& r : TableRows(dom, "pairs")) {
    const int i = std::stoi(r.attrs.at("data-i")), j = std::stoi(r.attrs.at("data-j"));
    if (blurred.count(i) && blurred.count(j)) both_blurred.insert({i, j});
  }
  ASSERT_FALSE(marked.empty());
  for (const auto& [i, j] : marked)
    EXPECT_TRUE(blurred.count(i) || blurred.count(j)) << "pair " << i << "-" << j << " failed outside the dirty patch";
  size_t caught = 0;
  for (const auto& p : both_blurred) caught += marked.count(p);
  EXPECT_GE(4 * caught, 3 * both_blurred.size()) << caught << " of " << both_blurred.size()
                                                   << " pairs inside the patch marked";
}

// With a map, the comb is drawn over the map's mosaic preview: the preview
// is copied beside the page and loads (the only request beyond the page and
// uPlot), and its placement (preview.json) covers every footprint of the
// map's poses in the same world frame, to within a preview pixel.
TEST(ReportPage, TheMapsMosaicLiesUnderTheFootprints) {
  const auto chromium = testing::Chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const fs::path dir = testing::TempDir("report-mosaic");
  const fs::path scan_dir = dir / "scan", diag = dir / "diag", map = dir / "map", out = dir / "report";
  ASSERT_EQ(RunCombwatch("sim --preset small --seed 6 --quiet --scan-id mosaic --out " + scan_dir.string()), 0);
  ASSERT_EQ(RunCombwatch("diagnose " + scan_dir.string() + " --out " + diag.string() + " --quiet"), 0);
  ASSERT_EQ(RunCombwatch("map " + scan_dir.string() + " --out " + map.string() + " --quiet"), 0);
  auto preview = ReadMosaicPreview(map);
  ASSERT_TRUE(preview.ok()) << preview.error().message;
  ASSERT_TRUE(*preview) << "the map wrote no preview.json";
  const MosaicPreview& pv = **preview;
  auto scan = LoadScan(scan_dir);
  ASSERT_TRUE(scan.ok());
  auto poses = ReadPoseCsv(map / "poses.csv");
  ASSERT_TRUE(poses.ok());
  const double w = scan->meta.width, h = scan->meta.height;
  size_t footprints = 0;
  for (const auto& pose : poses->poses) {
    if (!pose) continue;
    ++footprints;
    for (const auto& [u, v] : {std::pair{-0.5, -0.5}, {w - 0.5, -0.5}, {w - 0.5, h - 0.5}, {-0.5, h - 0.5}}) {
      const double x = pose->a * u + pose->b * v + pose->tx, y = pose->c * u + pose->d * v + pose->ty;
      EXPECT_GE(x, pv.origin[0] - pv.pixel_size[0]);
      EXPECT_GE(y, pv.origin[1] - pv.pixel_size[1]);
      EXPECT_LE(x, pv.origin[0] + pv.width * pv.pixel_size[0]);
      EXPECT_LE(y, pv.origin[1] + pv.height * pv.pixel_size[1]);
    }
  }
  ASSERT_EQ(footprints, scan->frames.size());

  ASSERT_EQ(RunCombwatch("report " + scan_dir.string() + " " + diag.string() + " --map " + map.string() + " --out " +
                         out.string()),
            0);
  // The page's copy: a JPEG at most 2200 px wide covering the same world
  // extent as the map's preview.
  const cv::Mat shown = cv::imread((out / "mosaic-preview.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(shown.empty());
  EXPECT_LE(shown.cols, 2200);
  const std::string html = ReadFile(out / "index.html");
  const std::string open_tag = "<script type=\"application/json\" id=\"report-data\">";
  const size_t begin = html.find(open_tag) + open_tag.size();
  const nlohmann::json data = nlohmann::json::parse(html.substr(begin, html.find("</script>", begin) - begin));
  const nlohmann::json& placed = data.at("preview");
  EXPECT_EQ(placed.at("href"), "mosaic-preview.jpg");
  EXPECT_EQ(placed.at("width").get<int>(), shown.cols);
  EXPECT_EQ(placed.at("height").get<int>(), shown.rows);
  for (int k = 0; k < 2; ++k) {
    const double ps = placed["pixel_size"][k].get<double>(), o = placed["origin"][k].get<double>();
    const int n = placed[k == 0 ? "width" : "height"].get<int>();
    const int n_map = k == 0 ? pv.width : pv.height;
    EXPECT_NEAR(o - 0.5 * ps, pv.origin[k] - 0.5 * pv.pixel_size[k], 1e-6) << "axis " << k;
    EXPECT_NEAR(o + (n - 0.5) * ps, pv.origin[k] + (n_map - 0.5) * pv.pixel_size[k], 1e-6) << "axis " << k;
  }
  auto server = testing::PageServer::Start(out);
  ASSERT_TRUE(server.ok()) << server.error().message;
  testing::HeadlessChromium browser{*chromium, dir / "profile", dir / "chromium.log"};
  ASSERT_EQ(browser.Run("--dump-dom", (*server)->url() + "index.html", dir / "dom.html"), 0) << ReadFile(browser.log);
  (*server)->Stop();
  const std::string dom = ReadFile(dir / "dom.html");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-errors"), "0");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-preview"), "drawn");
  EXPECT_EQ((*server)->TargetsWithStatus(), (std::set<std::string>{"/index.html 200", "/uplot/uPlot.iife.min.js 200",
                                                                   "/uplot/uPlot.min.css 200", "/mosaic-preview.jpg 200"}));
  // Without the map, no preview and no stale copy of one.
  ASSERT_EQ(RunCombwatch("report " + scan_dir.string() + " " + diag.string() + " --out " + out.string()), 0);
  EXPECT_FALSE(fs::exists(out / "mosaic-preview.jpg"));
}

// A BeesBook scan (real comb, moving bees), diagnosed, mapped and reported:
// the page opens with no error, no console line and no failed request; its
// pairs are the diagnosis' pairs; the map's 4096 px preview is shrunk to the
// page's 2200 px and drawn. Skips without ../shared.
TEST(ReportPage, ABeesBookScansReportOpensCleanOverItsMosaic) {
  const auto chromium = testing::Chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const auto data = testing::BeesbookDir();
  if (!data) GTEST_SKIP() << "../shared/data/beesbook absent";
  const fs::path dir = testing::TempDir("report-beesbook");
  const fs::path scan_dir = dir / "scan", diag = dir / "diag", map = dir / "map", out = dir / "report";
  ASSERT_EQ(RunCombwatch("beesbook-scan " + data->string() + " --hive 2016 --seed 3 --out " + scan_dir.string()), 0);
  ASSERT_EQ(RunCombwatch("diagnose " + scan_dir.string() + " --out " + diag.string() + " --quiet"), 0);
  ASSERT_EQ(RunCombwatch("map " + scan_dir.string() + " --out " + map.string() + " --quiet"), 0);
  ASSERT_EQ(RunCombwatch("report " + scan_dir.string() + " " + diag.string() + " --map " + map.string() + " --out " +
                         out.string()),
            0);
  const nlohmann::json diagnosis = nlohmann::json::parse(ReadFile(diag / "diagnostics.json"));
  const cv::Mat map_preview = cv::imread((map / "preview.png").string(), cv::IMREAD_GRAYSCALE);
  const cv::Mat shown = cv::imread((out / "mosaic-preview.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(map_preview.empty());
  ASSERT_FALSE(shown.empty());
  EXPECT_EQ(shown.cols, std::min(map_preview.cols, 2200));

  auto server = testing::PageServer::Start(out);
  ASSERT_TRUE(server.ok()) << server.error().message;
  testing::HeadlessChromium browser{*chromium, dir / "profile", dir / "chromium.log"};
  const std::string url = (*server)->url() + "index.html";
  ASSERT_EQ(browser.Run("--dump-dom", url, dir / "dom.html"), 0) << ReadFile(browser.log);
  const std::string dom = ReadFile(dir / "dom.html");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-ready"), "1");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-errors"), "0");
  EXPECT_EQ(testing::ElementAttribute(dom, "status", "data-preview"), "drawn");
  std::vector<nlohmann::json> adjacent;
  for (const auto& p : diagnosis["pairs"])
    if (p["kind"] == "intra" && p["step"] == 1) adjacent.push_back(p);
  const auto pairs = TableRows(dom, "pairs");
  ASSERT_EQ(pairs.size(), adjacent.size());
  for (size_t k = 0; k < pairs.size(); ++k) {
    EXPECT_EQ(pairs[k].attrs.at("data-success"), adjacent[k]["success"].get<bool>() ? "1" : "0") << k;
    EXPECT_DOUBLE_EQ(std::stod(pairs[k].cells[8]), adjacent[k]["e_grad"].get<double>()) << k;
  }
  const fs::path shot = dir / "shot.png";
  ASSERT_EQ(browser.Run("--window-size=1280,1400 --screenshot=" + shot.string(), url, dir / "shot.txt"), 0);
  const cv::Mat image = cv::imread(shot.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty());
  cv::Scalar mean, stddev;
  cv::meanStdDev(image(cv::Rect(40, 450, 1000, 400)), mean, stddev);
  EXPECT_GT(stddev[0], 10.0) << "the comb looks blank";
  (*server)->Stop();
  EXPECT_EQ((*server)->TargetsWithStatus(), (std::set<std::string>{"/index.html 200", "/uplot/uPlot.iife.min.js 200",
                                                                   "/uplot/uPlot.min.css 200", "/mosaic-preview.jpg 200"}));
  const auto console = testing::ConsoleLines(browser.log);
  EXPECT_TRUE(console.empty()) << console.size() << " console lines, first: " << console.front();
}

// A scan whose successful pairs all measured the translation alone has no
// affine figure, and one without a successful pair no correction: each is
// a gap in the trend (NaN, null in the page's data), never a 0.
TEST(ReportData, AFigureNoPairMeasuredIsAGapInTheTrend) {
  ScanSummary s;
  s.correction_norm = {0.5, 0.6, 0.1, 0.9, 3};
  const TrendPoint carpet = TrendPointOf("carpet", 1, s, "OK");
  EXPECT_TRUE(std::isnan(carpet.affine_deviation_median));
  EXPECT_DOUBLE_EQ(carpet.correction_median_px, 0.5);
  s.affine_deviation = {0.004, 0.004, 0.0, 0.005, 3};
  EXPECT_DOUBLE_EQ(TrendPointOf("clear", 1, s, "OK").affine_deviation_median, 0.004);
  const TrendPoint none = TrendPointOf("dark", 1, ScanSummary{}, "OK");
  EXPECT_TRUE(std::isnan(none.correction_median_px));
}

// The page's copy of a preview wider than 2200 px is shrunk by an exact
// factor (4 here) and placed so that it covers the same world extent; a
// preview that cannot be read leaves the page without it, with a warning.
TEST(ReportData, AShrunkPreviewKeepsItsWorldExtent) {
  const fs::path dir = testing::TempDir("report-shrink");
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --rows 2 --cols 4 --scan-id shrink --out " + (dir / "scan").string()),
            0);
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --out " + (dir / "diag").string() + " --quiet"), 0);
  auto scan = LoadScan(dir / "scan");
  ASSERT_TRUE(scan.ok());
  auto diagnosis = ReadDiagnosisFile(dir / "diag" / "diagnostics.json");
  ASSERT_TRUE(diagnosis.ok());
  fs::create_directories(dir / "plots");
  for (const char* name : {"uPlot.iife.min.js", "uPlot.min.css", "LICENSE.txt"}) std::ofstream(dir / "plots" / name) << "x";
  cv::Mat wide(440, 8800, CV_8UC1);
  for (int y = 0; y < wide.rows; ++y)
    for (int x = 0; x < wide.cols; ++x) wide.at<uchar>(y, x) = uchar((x / 4 + y / 4) % 256);
  ASSERT_TRUE(cv::imwrite((dir / "preview.png").string(), wide));
  MosaicPreview pv;
  pv.png = dir / "preview.png";
  pv.layer = "mosaic";
  pv.width = wide.cols;
  pv.height = wide.rows;
  pv.origin = {10.25, -3.5};
  pv.pixel_size = {2.0, 3.0};
  ReportInputs in;
  in.scan = &*scan;
  in.diagnosis = &*diagnosis;
  in.preview = pv;
  std::vector<std::string> warnings;
  ASSERT_TRUE(WriteReport(in, dir / "out", dir / "plots", &warnings).ok());
  EXPECT_TRUE(warnings.empty());
  const cv::Mat shown = cv::imread((dir / "out" / "mosaic-preview.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_EQ(shown.cols, 2200);
  ASSERT_EQ(shown.rows, 110);
  const std::string html = ReadFile(dir / "out" / "index.html");
  const std::string open_tag = "<script type=\"application/json\" id=\"report-data\">";
  const size_t begin = html.find(open_tag) + open_tag.size();
  const nlohmann::json placed = nlohmann::json::parse(html.substr(begin, html.find("</script>", begin) - begin))["preview"];
  // Factor 4: the shrunk pixel (0, 0) averages source pixels 0..3, centred at 1.5.
  EXPECT_DOUBLE_EQ(placed["pixel_size"][0].get<double>(), 8.0);
  EXPECT_DOUBLE_EQ(placed["pixel_size"][1].get<double>(), 12.0);
  EXPECT_DOUBLE_EQ(placed["origin"][0].get<double>(), 10.25 + 1.5 * 2.0);
  EXPECT_DOUBLE_EQ(placed["origin"][1].get<double>(), -3.5 + 1.5 * 3.0);
  // The bright column at source x = 4k..4k+3 lands on shrunk column k.
  EXPECT_NEAR(shown.at<uchar>(50, 100), wide.at<uchar>(200, 401), 3.0);

  // An unreadable preview: the page without it, and a warning.
  std::ofstream(dir / "broken.png") << "not a png";
  in.preview->png = dir / "broken.png";
  warnings.clear();
  ASSERT_TRUE(WriteReport(in, dir / "out", dir / "plots", &warnings).ok());
  ASSERT_EQ(warnings.size(), 1u);
  EXPECT_NE(warnings[0].find("without the mosaic"), std::string::npos) << warnings[0];
  EXPECT_FALSE(fs::exists(dir / "out" / "mosaic-preview.jpg"));
  EXPECT_EQ(ReadFile(dir / "out" / "index.html").find("\"preview\":{"), std::string::npos);
}

TEST(ReportCommand, RefusesAnotherScansDiagnosisAndMissingInput) {
  const fs::path dir = testing::TempDir("report-cli");
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --rows 2 --cols 4 --scan-id one --out " + (dir / "one").string()),
            0);
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --rows 2 --cols 4 --scan-id two --out " + (dir / "two").string()),
            0);
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "one").string() + " --out " + (dir / "d1").string() + " --quiet"), 0);
  EXPECT_EQ(
      RunCombwatch("report " + (dir / "two").string() + " " + (dir / "d1").string() + " --out " + (dir / "r").string()),
      1);
  EXPECT_FALSE(fs::exists(dir / "r" / "index.html"));
  EXPECT_EQ(RunCombwatch("report " + (dir / "one").string() + " " + (dir / "missing").string() + " --out " +
                   (dir / "r").string()),
            1);
  EXPECT_EQ(RunCombwatch("report " + (dir / "one").string() + " " + (dir / "d1").string() + " --history " +
                   (dir / "no.db").string() + " --out " + (dir / "r").string()),
            1);
  EXPECT_EQ(
      RunCombwatch("report " + (dir / "one").string() + " " + (dir / "d1").string() + " --out " + (dir / "r").string()),
      0);
  EXPECT_TRUE(fs::exists(dir / "r" / "index.html"));
}

}  // namespace
}  // namespace combwatch
