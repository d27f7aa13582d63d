// combwatch diagnose: register intra-row neighbours and report the gantry's health.
#include <algorithm>
#include <cstdio>

#include "daemon/cli/cli_common.h"
#include "diagnostics/diagnose.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct DiagnoseArgs {
  std::string scan, out;
  int threads = 0, neighbours = 2, levels = 1;
  double consistency_px = DiagnoseOptions{}.consistency_px;
  std::string heatmaps = "auto", weights = "none", onnx_model, contrast = "local", fit = "translation-first";
  bool no_robust = false, no_consistency = false, quiet = false;
};

void Bind(CLI::App& c, DiagnoseArgs& a) {
  c.add_option("scan", a.scan, "Scan directory (combwatch-scan/1)")->required();
  c.add_option("--out", a.out, "Output directory for diagnostics.json")->required();
  c.add_option("--threads", a.threads, "Registration threads (default: all cores)");
  c.add_option("--neighbours", a.neighbours,
               "N_r: pairs with the next N frames of the row (>= 2 enables the triangle consistency check)")
      ->capture_default_str();
  c.add_option("--levels", a.levels, "Pyramid levels of the intra-row KLT")->capture_default_str();
  c.add_option("--heatmaps", a.heatmaps, "auto | scan | onnx | none")->capture_default_str();
  c.add_option("--weights", a.weights,
               "Bee weighting from heatmaps: none | binary | distance (heatmaps give the occlusion figure either "
               "way; none measured best, see docs/diagnostics.md)")
      ->capture_default_str();
  c.add_option("--onnx-model", a.onnx_model, "Bee segmentation model (.onnx) for --heatmaps onnx");
  c.add_option("--contrast", a.contrast,
               "Contrast equalisation: local (shift-covariant, default) | clahe (the reference) | none")
      ->capture_default_str();
  c.add_option("--fit", a.fit,
               "translation-first (the translation alone, then the affine part where it is determined) | affine")
      ->capture_default_str();
  c.add_flag("--no-robust", a.no_robust, "Disable the model-free robust re-weighting");
  c.add_option("--consistency-px", a.consistency_px,
               "Largest closure error of a row triangle (T_ik against T_ij T_jk) that still corroborates")
      ->capture_default_str();
  c.add_flag("--no-consistency", a.no_consistency, "Accept pairs on the KLT criterion alone");
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
}

int Run(const DiagnoseArgs& a) {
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
  if (a.fit != "translation-first" && a.fit != "affine") return Fail("--fit must be translation-first or affine");
  o.klt.translation_first = a.fit == "translation-first";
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

}  // namespace

void AddDiagnoseCommand(CLI::App& app, Subcommands& out) {
  Register<DiagnoseArgs>(app, out, "diagnose",
                         "Register intra-row neighbours of a scan and report the gantry's health", Bind, Run);
}

}  // namespace combwatch::cli
