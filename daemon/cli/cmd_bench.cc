// combwatch bench and beesbook-scan: the measurement harnesses of bench/.
#include <cstdio>

#include "sim/fixtures/pair_bench.h"
#include "sim/fixtures/static_camera_tiles.h"
#include "daemon/cli/cli_common.h"

namespace combwatch::cli {
namespace {

struct BenchArgs {
  std::string sizes = "960x540,1920x1080";
  int pairs = 8;
  bool no_ecc = false;
  uint64_t seed = 11;
  double coverage = 0.3;
};

void BindBench(CLI::App& c, BenchArgs& a) {
  c.add_option("--sizes", a.sizes, "Comma-separated WIDTHxHEIGHT list")->capture_default_str();
  c.add_option("--pairs", a.pairs, "Pairs per size")->capture_default_str();
  c.add_option("--seed", a.seed, "Simulation seed")->capture_default_str();
  c.add_option("--coverage", a.coverage, "Bee coverage of the simulated comb")->capture_default_str();
  c.add_flag("--no-ecc", a.no_ecc, "Skip the ECC baseline");
}

int RunBench(const BenchArgs& a) {
  bench::PairBenchOptions o;
  o.sizes.clear();
  const std::string& list = a.sizes;
  size_t pos = 0;
  while (pos <= list.size()) {
    const size_t comma = list.find(',', pos);
    const std::string item = list.substr(pos, comma == std::string::npos ? std::string::npos : comma - pos);
    int w = 0, h = 0;
    if (std::sscanf(item.c_str(), "%dx%d", &w, &h) != 2 || w < 64 || h < 64 || w > 8192 || h > 8192) {
      return Fail("--sizes: '" + item + "' is not WIDTHxHEIGHT (64..8192)");
    }
    o.sizes.emplace_back(w, h);
    if (comma == std::string::npos) break;
    pos = comma + 1;
  }
  o.pairs = a.pairs;
  o.ecc = !a.no_ecc;
  o.seed = a.seed;
  o.bee_coverage = a.coverage;
  auto rows = bench::RunPairBench(o);
  if (!rows.ok()) return Fail(rows.error().message);
  std::printf("%s", bench::FormatPairBench(*rows).c_str());
  return 0;
}

struct BeesbookArgs {
  std::string data, out;
  std::string hive = "2016";
  int width = 960, height = 540;
  uint64_t seed = 3;
  bench::BeesbookScanOptions geometry;  // steps and odometry errors
};

void BindBeesbook(CLI::App& c, BeesbookArgs& a) {
  c.add_option("data", a.data, "Directory with c0_2016_*.png / c0_2015_*.png")->required();
  c.add_option("--out", a.out, "Scan directory to write")->required();
  c.add_option("--hive", a.hive, "2016 (moderate bees) or 2015 (bee carpet)")->capture_default_str();
  c.add_option("--width", a.width, "Tile width")->capture_default_str();
  c.add_option("--height", a.height, "Tile height")->capture_default_str();
  c.add_option("--seed", a.seed, "Odometry noise seed")->capture_default_str();
  auto& g = a.geometry;
  c.add_option("--step-x", g.step_x, "Step within a row, share of the tile width")->check(CLI::Range(0.05, 0.9))
      ->capture_default_str();
  c.add_option("--step-y", g.step_y, "Step between rows, share of the tile height")->check(CLI::Range(0.05, 1.0))
      ->capture_default_str();
  c.add_option("--phase-x", g.phase_x, "Start offset inside the comb region, px")->check(CLI::Range(0, 2000))
      ->capture_default_str();
  c.add_option("--phase-y", g.phase_y, "Start offset inside the comb region, px")->check(CLI::Range(0, 2000))
      ->capture_default_str();
  c.add_option("--noise-px", g.noise_px, "Per-frame odometry noise, sigma px")->check(CLI::Range(0.0, 50.0))
      ->capture_default_str();
  c.add_option("--drift-px", g.drift_px, "Per-step odometry drift, px, opposite in reverse rows")
      ->check(CLI::Range(-10.0, 10.0))->capture_default_str();
  c.add_option("--scale-error", g.scale_error, "Odometry scale error (0.01 = the gantry reports 1% more travel)")
      ->check(CLI::Range(-0.1, 0.1))->capture_default_str();
  c.add_option("--backlash-px", g.backlash_px, "Odometry x offset of every reverse row, px")
      ->check(CLI::Range(-50.0, 50.0))->capture_default_str();
  c.add_option("--jump-px", g.jump_px, "Size of a lasting odometry jump (a lost encoder step), px")
      ->check(CLI::Range(0.0, 100.0))->capture_default_str();
  c.add_option("--jump-every", g.jump_every, "A jump after every N-th frame (0: none)")->check(CLI::Range(0, 100000))
      ->capture_default_str();
}

int RunBeesbookScan(const BeesbookArgs& a) {
  auto frames = bench::LoadBeesbookFrames(a.data, "c0_" + a.hive + "_");
  if (!frames.ok()) return Fail(frames.error().message);
  bench::BeesbookScanOptions o = a.geometry;
  o.width = a.width;
  o.height = a.height;
  o.seed = a.seed;
  o.scan_id = "beesbook-" + a.hive;
  Status st = bench::WriteBeesbookScan(*frames, a.out, o);
  if (!st.ok()) return Fail(st.error().message);
  std::printf("wrote %s\n", a.out.c_str());
  return 0;
}

}  // namespace

void AddBenchCommands(CLI::App& app, Subcommands& out) {
  Register<BenchArgs>(app, out, "bench", "Speed and accuracy of one intra-row pair against OpenCV's ECC", BindBench,
                      RunBench);
  Register<BeesbookArgs>(app, out, "beesbook-scan",
                         "Cut a serpentine scan with truth from the static BeesBook frames (evaluation data)",
                         BindBeesbook, RunBeesbookScan);
}

}  // namespace combwatch::cli
