// combwatch sim: write a simulated serpentine scan.
#include <cstdio>
#include <optional>

#include "daemon/cli/cli_common.h"
#include "sim/sim.h"

namespace combwatch::cli {
namespace {

struct SimArgs {
  std::string preset = "small";
  std::string out;
  uint64_t seed = 1;
  int rows = 0, cols = 0, width = 0, height = 0;
  double coverage = -1;
  double overlap_x = -1, blur = -1, noise = -1;
  std::vector<double> dirty_patch, comb_offset;
  std::optional<uint64_t> comb_seed;
  std::optional<double> scale_error_x, scale_error_y;
  std::string robot, side;
  int threads = 0;
  bool no_heatmaps = false, sixteen_bit = false, quiet = false;
  std::string scan_id;
};

void Bind(CLI::App& c, SimArgs& a) {
  c.add_option("--preset", a.preset, "small | hive | dense | drift")->capture_default_str();
  c.add_option("--out", a.out, "Scan directory to write (must not exist)")->required();
  c.add_option("--seed", a.seed, "Random seed (same seed, same scan)")->capture_default_str();
  c.add_option("--rows", a.rows, "Override the preset's rows");
  c.add_option("--cols", a.cols, "Override the preset's frames per row");
  c.add_option("--width", a.width, "Override the image width (px)");
  c.add_option("--height", a.height, "Override the image height (px)");
  c.add_option("--comb-seed", a.comb_seed,
               "Seed of the comb alone (default: --seed): scans with one comb seed and different seeds are repeated "
               "scans of one comb with other bees, lighting and gantry errors");
  c.add_option("--comb-offset-mm", a.comb_offset, "X Y: where the comb lies against the gantry's zero, mm (re-homing)")
      ->expected(2);
  c.add_option("--coverage", a.coverage, "Bee coverage of the comb (0 = none, 1 = carpet)");
  c.add_option("--overlap-x", a.overlap_x, "Override the overlap of neighbours within a row (0..1)");
  c.add_option("--scale-error-x", a.scale_error_x,
               "Odometry scale error along x: reported = true * (1 + e) (a drift fault; the preset's is 0.004)");
  c.add_option("--scale-error-y", a.scale_error_y, "The same along y");
  c.add_option("--blur", a.blur, "Optical blur sigma, px (focus loss: registration fails; the preset's is 0.6)");
  c.add_option("--noise", a.noise, "Sensor noise sigma, 8-bit levels");
  c.add_option("--dirty-patch", a.dirty_patch,
               "X0,Y0,X1,Y1: frames taken with the gantry inside this rectangle (mm) are blurred, as through dirty glass")
      ->delimiter(',')
      ->expected(4);
  c.add_option("--scan-id", a.scan_id, "scan_id written to scan.json");
  c.add_option("--robot", a.robot, "robot written to scan.json");
  c.add_option("--side", a.side, "side written to scan.json");
  c.add_option("--threads", a.threads, "Render threads (default: all cores)");
  c.add_flag("--no-heatmaps", a.no_heatmaps, "Do not write heatmaps/");
  c.add_flag("--16bit", a.sixteen_bit, "Write 16-bit frames");
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
}

int Run(const SimArgs& a) {
  auto preset = sim::SimOptions::Preset(a.preset);
  if (!preset.ok()) return Fail(preset.error().message);
  sim::SimOptions o = *preset;
  o.seed = a.seed;
  if (a.rows) o.gantry.rows = a.rows;
  if (a.cols) o.gantry.cols = a.cols;
  if (a.width) o.gantry.width = a.width;
  if (a.height) o.gantry.height = a.height;
  if (a.coverage >= 0) o.bees.coverage = a.coverage;
  o.comb_seed = a.comb_seed;
  if (!a.comb_offset.empty()) o.comb.offset_mm = {a.comb_offset[0], a.comb_offset[1]};
  if (a.overlap_x >= 0) o.gantry.overlap_x = a.overlap_x;
  if (a.scale_error_x) o.odometry.scale_error_x = *a.scale_error_x;
  if (a.scale_error_y) o.odometry.scale_error_y = *a.scale_error_y;
  if (a.blur >= 0) o.lighting.blur_sigma_px = a.blur;
  if (a.noise >= 0) o.lighting.noise_sigma = a.noise;
  if (!a.dirty_patch.empty()) {
    const auto& d = a.dirty_patch;
    o.lighting.dirty_patch_mm = std::array<double, 4>{std::min(d[0], d[2]), std::min(d[1], d[3]), std::max(d[0], d[2]),
                                                     std::max(d[1], d[3])};
  }
  if (!a.scan_id.empty()) o.scan_id = a.scan_id;
  if (!a.robot.empty()) o.robot = a.robot;
  if (!a.side.empty()) o.side = a.side;
  o.write_heatmaps = !a.no_heatmaps;
  o.sixteen_bit = a.sixteen_bit;
  std::string why;
  if (!o.IsValid(&why)) return Fail("sim: " + why);
  ProgressBar bar("sim", a.quiet);
  Status st = sim::WriteSimScan(o, a.out, a.threads > 0 ? a.threads : HardwareThreads(),
                                [&](size_t d, size_t t) { bar(d, t); });
  if (!st.ok()) return Fail(st.error().message);
  if (!a.quiet) {
    std::printf("wrote %s: %d rows x %d frames of %dx%d (%s preset, seed %llu)\n", a.out.c_str(), o.gantry.rows,
                o.gantry.cols, o.gantry.width, o.gantry.height, a.preset.c_str(), (unsigned long long)a.seed);
  }
  return 0;
}

}  // namespace

void AddSimCommand(CLI::App& app, Subcommands& out) {
  Register<SimArgs>(app, out, "sim", "Write a simulated serpentine scan in the combwatch-scan/1 format", Bind, Run);
}

}  // namespace combwatch::cli
