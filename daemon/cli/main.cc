// combwatch: the command line over the libraries. Subcommands stay thin: the
// work is in core/, sim/, diagnostics/ and bench/, shared with the daemon.
//
// Exit status: 0 done; 1 failed (the one-line error says why); 2 bad usage;
// 3 done, but the input had defects that were reported and left out.
#include <unistd.h>

#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <string>
#include <thread>

#include <CLI/CLI.hpp>

#include "bench/static_camera_tiles.h"
#include "bench/pair_bench.h"
#include "core/scan/scan.h"
#include "daemon/process/memory.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/evaluate.h"
#include "sim/sim.h"

namespace fs = std::filesystem;
using namespace combwatch;

namespace {

constexpr int kExitFailed = 1;
constexpr int kExitUsage = 2;
constexpr int kExitInputDefects = 3;

int Fail(const std::string& message) {
  std::fprintf(stderr, "combwatch: %s\n", message.c_str());
  return kExitFailed;
}

// A one-line progress bar on a terminal; silent otherwise (logs, CI).
class ProgressBar {
 public:
  explicit ProgressBar(std::string label, bool quiet) : label_(std::move(label)), enabled_(!quiet && isatty(2)) {}
  ~ProgressBar() {
    if (enabled_ && drawn_) std::fprintf(stderr, "\n");
  }
  void operator()(size_t done, size_t total) {
    if (!enabled_ || total == 0) return;
    const int percent = int(100 * done / total);
    if (percent == last_ && done != total) return;
    last_ = percent;
    drawn_ = true;
    const int width = 30, filled = int(width * done / total);
    std::fprintf(stderr, "\r%-10s [%.*s%*s] %3d%% %zu/%zu", label_.c_str(), filled,
                 "##############################", width - filled, "", percent, done, total);
    std::fflush(stderr);
  }

 private:
  std::string label_;
  bool enabled_;
  bool drawn_ = false;
  int last_ = -1;
};

int HardwareThreads() { return int(std::max(1u, std::thread::hardware_concurrency())); }

Status WriteText(const fs::path& path, const std::string& text) {
  const fs::path tmp = path.string() + ".tmp";
  {
    std::ofstream out(tmp, std::ios::trunc);
    if (!out) return Error{path.string() + ": cannot write"};
    out << text;
    if (!out.flush()) return Error{path.string() + ": write failed"};
  }
  std::error_code ec;
  fs::rename(tmp, path, ec);
  if (ec) return Error{path.string() + ": " + ec.message()};
  return Status::Ok();
}

void PrintIssues(const std::vector<ScanIssue>& issues) {
  for (const auto& issue : issues) std::fprintf(stderr, "combwatch: %s\n", issue.ToString().c_str());
}

// ---- sim ----
struct SimArgs {
  std::string preset = "small";
  std::string out;
  uint64_t seed = 1;
  int rows = 0, cols = 0, width = 0, height = 0;
  double coverage = -1;
  int threads = 0;
  bool no_heatmaps = false, sixteen_bit = false, quiet = false;
  std::string scan_id;
};

int RunSim(const SimArgs& a) {
  auto preset = sim::SimOptions::Preset(a.preset);
  if (!preset.ok()) return Fail(preset.error().message);
  sim::SimOptions o = *preset;
  o.seed = a.seed;
  if (a.rows) o.gantry.rows = a.rows;
  if (a.cols) o.gantry.cols = a.cols;
  if (a.width) o.gantry.width = a.width;
  if (a.height) o.gantry.height = a.height;
  if (a.coverage >= 0) o.bees.coverage = a.coverage;
  if (!a.scan_id.empty()) o.scan_id = a.scan_id;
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

// ---- diagnose ----
struct DiagnoseArgs {
  std::string scan, out;
  int threads = 0, neighbours = 2, levels = 1;
  double consistency_px = DiagnoseOptions{}.consistency_px;
  std::string heatmaps = "auto", weights = "none", onnx_model, contrast = "local";
  bool no_robust = false, no_consistency = false, quiet = false;
};

int RunDiagnose(const DiagnoseArgs& a) {
  DiagnoseOptions o;
  o.threads = a.threads;
  o.neighbours = a.neighbours;
  o.klt.levels = a.levels;
  o.preprocess.levels = std::max(o.preprocess.levels, a.levels);
  o.klt.robust = !a.no_robust;
  o.require_consistency = !a.no_consistency;
  o.consistency_px = a.consistency_px;
  if (!ParseHeatmapSource(a.heatmaps, &o.heatmaps)) return Fail("--heatmaps must be auto, scan, onnx or none");
  if (!ParseWeightScheme(a.weights, &o.weights.scheme)) return Fail("--weights must be none, binary or distance");
  if (!ParseContrastMethod(a.contrast, &o.preprocess.contrast)) return Fail("--contrast must be local, clahe or none");
  o.onnx.model_path = a.onnx_model;
  if (!a.onnx_model.empty() && o.heatmaps == HeatmapSource::kAuto) o.heatmaps = HeatmapSource::kOnnx;
  std::string why;
  if (!o.IsValid(&why)) return Fail(why);

  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  ProgressBar bar("diagnose", a.quiet);
  auto d = DiagnoseScan(*scan, o, [&](size_t done, size_t total) { bar(done, total); });
  if (!d.ok()) return Fail(d.error().message);
  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec) return Fail(a.out + ": " + ec.message());
  Status st = WriteText(fs::path(a.out) / "diagnostics.json", ToJson(*d).dump(1) + "\n");
  if (!st.ok()) return Fail(st.error().message);
  PrintIssues(d->issues);
  if (!a.quiet) std::printf("%s", FormatSummary(*d).c_str());
  return d->issues.empty() ? 0 : kExitInputDefects;
}

// ---- evaluate ----
struct EvaluateArgs {
  std::string scan, dir;
  double wrong_px = 1.0;
};

int RunEvaluate(const EvaluateArgs& a) {
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  const fs::path path = fs::path(a.dir) / "diagnostics.json";
  std::ifstream in(path);
  if (!in) return Fail(path.string() + ": cannot read");
  nlohmann::json j;
  try {
    in >> j;
  } catch (const nlohmann::json::exception& e) {
    return Fail(path.string() + ": " + e.what());
  }
  auto d = DiagnosisFromJson(j);
  if (!d.ok()) return Fail(path.string() + ": " + d.error().message);
  auto ev = Evaluate(*scan, *d, a.wrong_px);
  if (!ev.ok()) return Fail(ev.error().message);
  std::printf("%s", ev->ToText().c_str());
  return 0;
}

// ---- bench ----
struct BenchArgs {
  std::string sizes = "960x540,1920x1080";
  int pairs = 8;
  bool no_ecc = false;
  uint64_t seed = 11;
  double coverage = 0.3;
};

int RunBench(const BenchArgs& a) {
  bench::PairBenchOptions o;
  o.sizes.clear();
  std::string list = a.sizes;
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
  int threads = 0;
  uint64_t seed = 3;
};

int RunBeesbookScan(const BeesbookArgs& a) {
  auto frames = bench::LoadBeesbookFrames(a.data, "c0_" + a.hive + "_");
  if (!frames.ok()) return Fail(frames.error().message);
  bench::BeesbookScanOptions o;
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

int main(int argc, char** argv) {
  KeepLargeAllocations();
  CLI::App app{"combwatch: hardware diagnostics and comb mapping for robotic observation hives"};
  app.require_subcommand(1);
  app.set_version_flag("--version", "combwatch 0.1.0");

  SimArgs sim_args;
  auto* sim = app.add_subcommand("sim", "Write a simulated serpentine scan in the combwatch-scan/1 format");
  sim->add_option("--preset", sim_args.preset, "small | hive | dense")->capture_default_str();
  sim->add_option("--out", sim_args.out, "Scan directory to write (must not exist)")->required();
  sim->add_option("--seed", sim_args.seed, "Random seed (same seed, same scan)")->capture_default_str();
  sim->add_option("--rows", sim_args.rows, "Override the preset's rows");
  sim->add_option("--cols", sim_args.cols, "Override the preset's frames per row");
  sim->add_option("--width", sim_args.width, "Override the image width (px)");
  sim->add_option("--height", sim_args.height, "Override the image height (px)");
  sim->add_option("--coverage", sim_args.coverage, "Bee coverage of the comb (0 = none, 1 = carpet)");
  sim->add_option("--scan-id", sim_args.scan_id, "scan_id written to scan.json");
  sim->add_option("--threads", sim_args.threads, "Render threads (default: all cores)");
  sim->add_flag("--no-heatmaps", sim_args.no_heatmaps, "Do not write heatmaps/");
  sim->add_flag("--16bit", sim_args.sixteen_bit, "Write 16-bit frames");
  sim->add_flag("-q,--quiet", sim_args.quiet, "No progress or summary");

  DiagnoseArgs diag_args;
  auto* diag = app.add_subcommand("diagnose", "Register intra-row neighbours of a scan and report the gantry's health");
  diag->add_option("scan", diag_args.scan, "Scan directory (combwatch-scan/1)")->required();
  diag->add_option("--out", diag_args.out, "Output directory for diagnostics.json")->required();
  diag->add_option("--threads", diag_args.threads, "Registration threads (default: all cores)");
  diag->add_option("--neighbours", diag_args.neighbours, "N_r: pairs with the next N frames of the row (>= 2 "
                                                         "enables the triangle consistency check)")
      ->capture_default_str();
  diag->add_option("--levels", diag_args.levels, "Pyramid levels of the intra-row KLT")->capture_default_str();
  diag->add_option("--heatmaps", diag_args.heatmaps, "auto | scan | onnx | none")->capture_default_str();
  diag->add_option("--weights", diag_args.weights, "Bee weighting from heatmaps: none | binary | distance (heatmaps give the occlusion figure either way; "
                 "none measured best, see docs/diagnostics.md)")
      ->capture_default_str();
  diag->add_option("--onnx-model", diag_args.onnx_model, "Bee segmentation model (.onnx) for --heatmaps onnx");
  diag->add_option("--contrast", diag_args.contrast,
                   "Contrast equalisation: local (shift-covariant, default) | clahe (the reference) | none")
      ->capture_default_str();
  diag->add_flag("--no-robust", diag_args.no_robust, "Disable the model-free robust re-weighting");
  diag->add_option("--consistency-px", diag_args.consistency_px,
                   "Largest closure error of a row triangle (T_ik against T_ij T_jk) that still corroborates")
      ->capture_default_str();
  diag->add_flag("--no-consistency", diag_args.no_consistency, "Accept pairs on the KLT criterion alone");
  diag->add_flag("-q,--quiet", diag_args.quiet, "No progress or summary");

  EvaluateArgs eval_args;
  auto* eval = app.add_subcommand("evaluate", "Compare diagnose outputs with the scan's truth.csv");
  eval->add_option("scan", eval_args.scan, "Scan directory with truth.csv")->required();
  eval->add_option("dir", eval_args.dir, "Directory holding diagnostics.json")->required();
  eval->add_option("--wrong-px", eval_args.wrong_px, "Error above which an accepted pair counts as wrong")
      ->capture_default_str();

  BenchArgs bench_args;
  auto* bench = app.add_subcommand("bench", "Speed and accuracy of one intra-row pair against OpenCV's ECC");
  bench->add_option("--sizes", bench_args.sizes, "Comma-separated WIDTHxHEIGHT list")->capture_default_str();
  bench->add_option("--pairs", bench_args.pairs, "Pairs per size")->capture_default_str();
  bench->add_option("--seed", bench_args.seed, "Simulation seed")->capture_default_str();
  bench->add_option("--coverage", bench_args.coverage, "Bee coverage of the simulated comb")->capture_default_str();
  bench->add_flag("--no-ecc", bench_args.no_ecc, "Skip the ECC baseline");

  BeesbookArgs bb_args;
  auto* bb = app.add_subcommand("beesbook-scan",
                                "Cut a serpentine scan with truth from the static BeesBook frames (evaluation data)");
  bb->add_option("data", bb_args.data, "Directory with c0_2016_*.png / c0_2015_*.png")->required();
  bb->add_option("--out", bb_args.out, "Scan directory to write")->required();
  bb->add_option("--hive", bb_args.hive, "2016 (moderate bees) or 2015 (bee carpet)")->capture_default_str();
  bb->add_option("--width", bb_args.width, "Tile width")->capture_default_str();
  bb->add_option("--height", bb_args.height, "Tile height")->capture_default_str();
  bb->add_option("--seed", bb_args.seed, "Odometry noise seed")->capture_default_str();

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "combwatch: %s (see --help)\n", e.what());
    return kExitUsage;
  }
  if (sim->parsed()) return RunSim(sim_args);
  if (diag->parsed()) return RunDiagnose(diag_args);
  if (eval->parsed()) return RunEvaluate(eval_args);
  if (bench->parsed()) return RunBench(bench_args);
  if (bb->parsed()) return RunBeesbookScan(bb_args);
  return kExitUsage;
}
