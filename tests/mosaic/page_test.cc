// The mosaic as a user sees it: `combwatch sim` + `combwatch mosaic` write a
// map folder, the static server serves it, and Debian's headless Chromium
// loads index.html: the page opens, tiles are requested and drawn, nothing
// logs a console message or an error, and a screenshot is kept in
// <build>/test-artifacts/mosaic-page.png to look at. Skips when chromium is absent.
// Also `combwatch serve` as a process, and the mosaic command's exit codes.
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <optional>
#include <regex>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>

#include "tests/support/headless_chromium.h"
#include "tests/support/page_server.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;
using testing::RunCombwatch;
using testing::ReadFile;

// A map folder of the small simulated scan: truth poses and odometry.
fs::path SmallMap(const fs::path& dir) {
  EXPECT_EQ(RunCombwatch("sim --preset small --quiet --out " + (dir / "scan").string()), 0);
  EXPECT_EQ(RunCombwatch("mosaic " + (dir / "scan").string() + " --poses " + (dir / "scan" / "truth.csv").string() +
                   " --label truth --odometry --quiet --out " + (dir / "map").string()),
            0);
  return dir / "map";
}

std::optional<std::string> StatusAttribute(const std::string& dom, const std::string& name) {
  return testing::ElementAttribute(dom, "status", name);
}

TEST(MosaicPage, LoadsTilesWithoutErrorsInHeadlessChromium) {
  const auto chromium = testing::Chromium();
  if (!chromium) GTEST_SKIP() << "chromium is not installed (apt-get install chromium)";
  const auto dir = testing::TempDir("mosaic-page");
  const fs::path map = SmallMap(dir);
  ASSERT_TRUE(fs::exists(map / "index.html"));

  auto server = testing::PageServer::Start(map);
  ASSERT_TRUE(server.ok()) << server.error().message;
  const std::string url = (*server)->url() + "index.html";
  const fs::path artifacts = fs::path(COMBWATCH_BINARY_DIR) / "test-artifacts";
  fs::create_directories(artifacts);
  testing::HeadlessChromium browser{*chromium, dir / "profile", artifacts / "mosaic-page-chromium.log"};
  fs::remove(browser.log);

  // 1. The DOM after loading, the second layer picked through the URL as an
  // operator's link would: the page's own counters.
  ASSERT_EQ(browser.Run("--dump-dom", url + "#layer=odometry", dir / "dom.html"), 0) << ReadFile(browser.log);
  const std::string dom = ReadFile(dir / "dom.html");
  ASSERT_TRUE(StatusAttribute(dom, "data-tiles-loaded")) << dom;
  EXPECT_GT(std::stoi(*StatusAttribute(dom, "data-tiles-loaded")), 0) << dom;
  EXPECT_EQ(StatusAttribute(dom, "data-tiles-failed"), "0") << dom;
  EXPECT_EQ(StatusAttribute(dom, "data-errors"), "0") << dom;
  EXPECT_EQ(StatusAttribute(dom, "data-layer"), "odometry") << dom;
  EXPECT_NE(dom.find("truth (24 frames)"), std::string::npos);
  EXPECT_NE(dom.find("odometry only (24 frames)"), std::string::npos);

  // 2. A screenshot of the first layer, kept as an artefact.
  const fs::path shot = artifacts / "mosaic-page.png";
  fs::remove(shot);
  ASSERT_EQ(browser.Run("--window-size=1280,800 --screenshot=" + shot.string(), url, dir / "shot.txt"), 0);
  const cv::Mat image = cv::imread(shot.string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(image.empty()) << shot;
  EXPECT_EQ(image.cols, 1280);
  EXPECT_EQ(image.rows, 800);
  // The comb fills the middle of the viewer: texture, not a blank canvas.
  cv::Scalar mean, stddev;
  cv::meanStdDev(image(cv::Rect(440, 300, 400, 200)), mean, stddev);
  EXPECT_GT(stddev[0], 10.0) << shot << " looks blank";
  (*server)->Stop();

  // 3. The server saw the tiles of both layers and nothing that failed
  // (but the browser's own /favicon.ico probe, which the page does not make).
  size_t mosaic_tiles = 0, odometry_tiles = 0;
  for (const auto& e : (*server)->Requests()) {
    if (e.target != "/favicon.ico") {
      EXPECT_EQ(e.status, 200) << e.method << " " << e.target;
    }
    mosaic_tiles += e.target.rfind("/mosaic_files/", 0) == 0;
    odometry_tiles += e.target.rfind("/odometry_files/", 0) == 0;
  }
  EXPECT_GT(mosaic_tiles, 0u);
  EXPECT_GT(odometry_tiles, 0u);

  // 4. No console message at all: the page logs nothing when it works.
  const auto console = testing::ConsoleLines(browser.log);
  EXPECT_TRUE(console.empty()) << console.size() << " console lines, first: " << console.front();
}

// `combwatch serve` as a process: prints its URL, serves, stops on SIGTERM with 0.
TEST(ServeCommand, ServesAFolderUntilTerminated) {
  const auto dir = testing::TempDir("serve-cli");
  std::ofstream(dir / "index.html") << "<p>map</p>";
  int out[2];
  ASSERT_EQ(::pipe(out), 0);
  const pid_t pid = ::fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    ::dup2(out[1], 1);
    ::close(out[0]);
    ::close(out[1]);
    const std::string bin = testing::BinaryPath("combwatch").string(), root = dir.string();
    ::execl(bin.c_str(), bin.c_str(), "serve", root.c_str(), "--bind", "127.0.0.1:0", static_cast<char*>(nullptr));
    ::_exit(127);
  }
  ::close(out[1]);
  std::FILE* from = ::fdopen(out[0], "r");
  char line[512] = {};
  ASSERT_NE(std::fgets(line, sizeof line, from), nullptr);
  std::smatch match;
  const std::string first(line);
  ASSERT_TRUE(std::regex_search(first, match, std::regex("http://127\\.0\\.0\\.1:([0-9]+)/"))) << first;
  const int port = std::stoi(match[1].str());
  const std::string response = testing::RawHttp(port, "GET /index.html HTTP/1.1\r\nHost: x\r\n\r\n");
  EXPECT_EQ(response.rfind("HTTP/1.1 200 OK", 0), 0u) << response;
  EXPECT_NE(response.find("<p>map</p>"), std::string::npos);
  ASSERT_NE(std::fgets(line, sizeof line, from), nullptr);  // the access log line
  EXPECT_NE(std::string(line).find("GET /index.html 200 10"), std::string::npos) << line;
  ::kill(pid, SIGTERM);
  int status = 0;
  ASSERT_EQ(::waitpid(pid, &status, 0), pid);
  std::fclose(from);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0) << status;

  EXPECT_EQ(RunCombwatch("serve " + dir.string() + " --bind 0.0.0.0:0"), 1);  // not loopback: refused
  EXPECT_EQ(RunCombwatch("serve " + (dir / "missing").string() + " --bind 127.0.0.1:0"), 1);
}

TEST(MosaicCommand, ExitCodesAndDamagedInput) {
  const auto dir = testing::TempDir("mosaic-cli");
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --out " + (dir / "scan").string()), 0);
  const std::string scan = (dir / "scan").string();
  EXPECT_EQ(RunCombwatch("mosaic " + scan + " --out " + (dir / "a").string()), 2);  // no layer asked for
  EXPECT_EQ(
      RunCombwatch("mosaic " + scan + " --poses " + (dir / "nosuch.csv").string() + " --out " + (dir / "a").string()),
      1);
  EXPECT_FALSE(fs::exists(dir / "a" / "index.html"));
  // A damaged frame and a damaged pose row: reported (exit 3), the rest is drawn.
  std::ofstream(dir / "scan" / "frames" / "frame_000004.png", std::ios::trunc) << "not a png";
  std::string truth = ReadFile(dir / "scan" / "truth.csv");
  const size_t row = truth.find("\n7,");
  ASSERT_NE(row, std::string::npos);
  truth.insert(row + 3, "x");
  std::ofstream(dir / "poses.csv") << truth;
  EXPECT_EQ(RunCombwatch("mosaic " + scan + " --poses " + (dir / "poses.csv").string() + " --quiet --out " +
                   (dir / "b").string()),
            3);
  EXPECT_TRUE(fs::exists(dir / "b" / "mosaic.dzi"));
  EXPECT_TRUE(fs::exists(dir / "b" / "index.html"));
  EXPECT_TRUE(fs::exists(dir / "b" / "openseadragon" / "openseadragon.min.js"));
  for (const char* sub : {"mosaic", "serve", "bench-mosaic"})
    EXPECT_EQ(RunCombwatch(std::string(sub) + " --help"), 0) << sub;
}

}  // namespace
}  // namespace combwatch
