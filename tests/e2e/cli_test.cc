// The product path as a user runs it: the combwatch binary on a simulated scan
// and on scans cut from the real BeesBook frames.
#include <cstdlib>
#include <fstream>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <sys/wait.h>

#include "sim/fixtures/static_camera_tiles.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/evaluate.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
using testing::RunCombwatch;

TEST(Cli, SimDiagnoseEvaluate) {
  const auto dir = testing::TempDir("cli");
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --out " + (dir / "scan").string()), 0);
  // An unknown fit is refused before any work, on a scan that is fine.
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --fit similarity --out " + (dir / "o").string()),
            1);
  EXPECT_FALSE(std::filesystem::exists(dir / "o" / "diagnostics.json"));
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --quiet --out " + (dir / "out").string()), 0);
  std::ifstream in(dir / "out" / "diagnostics.json");
  nlohmann::json j;
  in >> j;
  EXPECT_EQ(j["format"], "combwatch-diagnostics/1");
  EXPECT_GE(j["summary"]["success_ratio"].get<double>(), 0.95);
  EXPECT_EQ(RunCombwatch("evaluate " + (dir / "scan").string() + " " + (dir / "out").string()), 0);
}

TEST(Cli, BadInputGivesOneLineErrorsAndExitCodes) {
  const auto dir = testing::TempDir("cli-bad");
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "missing").string() + " --out " + (dir / "o").string()), 1);
  EXPECT_EQ(RunCombwatch("diagnose"), 2);
  EXPECT_EQ(RunCombwatch("sim --preset nosuch --out " + (dir / "x").string()), 1);
  EXPECT_EQ(RunCombwatch("bench --sizes 12x"), 1);
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "missing").string() + " --contrast sharp --out " + (dir / "o").string()),
            1);
  // A scan with a damaged frame is still diagnosed, and the status says so.
  ASSERT_EQ(RunCombwatch("sim --preset small --quiet --out " + (dir / "scan").string()), 0);
  // An unknown fit is refused before any work, on a scan that is fine.
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --fit similarity --out " + (dir / "o").string()),
            1);
  EXPECT_FALSE(std::filesystem::exists(dir / "o" / "diagnostics.json"));
  std::ofstream(dir / "scan" / "frames" / "frame_000004.png", std::ios::trunc) << "not a png";
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --quiet --out " + (dir / "out").string()), 3);
  EXPECT_TRUE(std::filesystem::exists(dir / "out" / "diagnostics.json"));
  for (const char* sub : {"sim", "diagnose", "evaluate", "bench", "beesbook-scan"})
    EXPECT_EQ(RunCombwatch(std::string(sub) + " --help"), 0) << sub;
}

// Real comb, real moving bees, the whole diagnose path without heatmaps: a
// serpentine of windows, consecutive windows from different moments.
Evaluation DiagnoseBeesbook(const std::string& hive, bench::BeesbookScanOptions o = {}) {
  const auto data = testing::BeesbookDir();
  auto frames = bench::LoadBeesbookFrames(*data, "c0_" + hive + "_");
  EXPECT_TRUE(frames.ok());
  const auto dir = testing::TempDir("beesbook-" + hive) / "scan";
  EXPECT_TRUE(bench::WriteBeesbookScan(*frames, dir, o).ok());
  auto scan = LoadScan(dir);
  EXPECT_TRUE(scan.ok());
  DiagnoseOptions opt;
  opt.threads = 2;
  auto d = DiagnoseScan(*scan, opt);
  EXPECT_TRUE(d.ok());
  EXPECT_EQ(d->heatmap_source, "none");
  auto ev = Evaluate(*scan, *d);
  EXPECT_TRUE(ev.ok());
  return *ev;
}

TEST(Beesbook, ModerateHiveIsMeasuredRight) {
  if (!testing::BeesbookDir()) GTEST_SKIP() << "../shared/data/beesbook absent";
  const Evaluation ev = DiagnoseBeesbook("2016");
  ASSERT_GT(ev.adjacent, 40u);
  // The KLT measures at least 97 % of the pairs right; of those, the ones the
  // guards and the row accept are all right, and they are most of the scan.
  EXPECT_GE(double(ev.right), 0.97 * double(ev.adjacent));
  EXPECT_EQ(ev.accepted_wrong, 0u);
  EXPECT_GE(double(ev.accepted), 0.9 * double(ev.adjacent));
}

TEST(Beesbook, BeeCarpetNeverReportsAWrongSuccess) {
  if (!testing::BeesbookDir()) GTEST_SKIP() << "../shared/data/beesbook absent";
  const Evaluation ev = DiagnoseBeesbook("2015");
  EXPECT_EQ(ev.accepted_wrong, 0u);
  // Translation first: 30 of the 48 adjacent pairs are measured right (the
  // affine fit: 9), though the row still accepts few of them.
  EXPECT_GE(double(ev.right), 0.5 * double(ev.adjacent));
}

// The scans of bench/carpet_sweep.sh where the bees pulled accepted pairs'
// affine parts 0.2-0.4 % off (1.1-1.6 px at the frame's corners) while their
// triangles closed: the textbook predicted error accepted them; the
// cluster-robust one must not.
TEST(Beesbook, BeesThatPullTheAffinePartAreNotASuccess) {
  if (!testing::BeesbookDir()) GTEST_SKIP() << "../shared/data/beesbook absent";
  struct Case { const char* hive; int width, height; double step, noise; uint64_t seed; };
  for (const Case& c : {Case{"2016", 640, 360, 0.27, 5.0, 640}, Case{"2015", 640, 360, 0.27, 2.0, 640},
                        Case{"2015", 800, 450, 0.2, 2.0, 800}}) {
    bench::BeesbookScanOptions o;
    o.width = c.width;
    o.height = c.height;
    o.step_x = c.step;
    o.noise_px = c.noise;
    o.seed = c.seed;
    const Evaluation ev = DiagnoseBeesbook(c.hive, o);
    EXPECT_EQ(ev.accepted_wrong, 0u) << c.hive << " " << c.width << "x" << c.height << ": worst accepted "
                                     << ev.max_accepted_error << " px";
    EXPECT_GT(ev.accepted_right, 0u);
  }
}

}  // namespace
}  // namespace combwatch

namespace combwatch {
namespace {

TEST(Cli, OnnxHeatmapsAndSixteenBitFramesGoThroughDiagnose) {
  const auto dir = testing::TempDir("cli-onnx");
  ASSERT_EQ(RunCombwatch("sim --preset small --16bit --no-heatmaps --quiet --out " + (dir / "scan").string()), 0);
  // 16-bit frames, no heatmaps: model-free weighting, occlusion from the KLT.
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --quiet --out " + (dir / "plain").string()), 0);
  auto scan = LoadScan(dir / "scan");
  ASSERT_TRUE(scan.ok());
  {
    std::ifstream in(dir / "plain" / "diagnostics.json");
    nlohmann::json j;
    in >> j;
    EXPECT_EQ(j["heatmaps"], "none");
    auto d = DiagnosisFromJson(j);
    ASSERT_TRUE(d.ok());
    auto ev = Evaluate(*scan, *d);
    ASSERT_TRUE(ev.ok());
    EXPECT_EQ(ev->accepted_wrong, 0u);
    EXPECT_LE(ev->accepted_error.median, 0.05);
  }
  // A segmentation network through OpenCV DNN (the tiny model the tools build).
  const std::string model = (dir / "bee.onnx").string();
  const std::string make = "/usr/bin/python3 " + std::string(COMBWATCH_SOURCE_DIR) +
                           "/scripts/make_tiny_bee_model.py " + model + " >/dev/null 2>&1";
  if (std::system(make.c_str()) != 0) GTEST_SKIP() << "/usr/bin/python3 with onnx not available";
  ASSERT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --quiet --onnx-model " + model + " --out " +
                   (dir / "onnx").string()),
            0);
  std::ifstream in(dir / "onnx" / "diagnostics.json");
  nlohmann::json j;
  in >> j;
  EXPECT_EQ(j["heatmaps"], "onnx");
  EXPECT_EQ(j["pairs"][0]["occlusion_source"], "heatmap");
  EXPECT_GT(j["summary"]["success_ratio"].get<double>(), 0.5);
  // A model file that is not one: a clear error, nothing written.
  std::ofstream(dir / "bad.onnx") << "garbage";
  EXPECT_EQ(RunCombwatch("diagnose " + (dir / "scan").string() + " --quiet --onnx-model " +
                         (dir / "bad.onnx").string() + " --out " + (dir / "bad").string()),
            1);
  EXPECT_FALSE(std::filesystem::exists(dir / "bad" / "diagnostics.json"));
}

}  // namespace
}  // namespace combwatch
