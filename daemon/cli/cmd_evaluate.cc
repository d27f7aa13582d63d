// combwatch evaluate: compare outputs with the scan's truth.csv.
#include <cstdio>

#include "core/mapping/map_job.h"
#include "daemon/cli/cli_common.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/evaluate.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct EvaluateArgs {
  std::string scan, dir;
  double wrong_px = 1.0;
  bool pairs = false;
};

void Bind(CLI::App& c, EvaluateArgs& a) {
  c.add_option("scan", a.scan, "Scan directory with truth.csv")->required();
  c.add_option("dir", a.dir, "Directory holding diagnostics.json (combwatch diagnose) and/or poses.csv (combwatch map)")
      ->required();
  c.add_option("--wrong-px", a.wrong_px, "Error above which an accepted pair counts as wrong")->capture_default_str();
  c.add_flag("--pairs", a.pairs, "Also list every pair: its error against truth, the odometry start's, and why it was declined");
}

void PrintPairs(const Diagnosis& d, const Evaluation& ev) {
  std::printf("i\tj\tstep\trow\taccepted\terror_px\todometry_px\tconsistency\te_grad\tchanged\tinliers\tpredicted_px\titerations\tfailure\n");
  for (size_t k = 0; k < ev.pairs.size() && k < d.pairs.size(); ++k) {
    const PairDiagnosis& p = d.pairs[k];
    const PairError& e = ev.pairs[k];
    std::printf("%d\t%d\t%d\t%d\t%d\t%.3f\t%.3f\t%s\t%.3f\t%.3f\t%.3f\t%.3f\t%d\t%s\n", p.i, p.j, p.step, p.row,
                int(p.success), e.error_px, e.odometry_error_px, ConsistencyName(p.consistency), p.klt.e_grad,
                p.klt.changed_share, p.klt.inlier_share, p.klt.predicted_error_px, p.klt.iterations,
                p.klt.failure.c_str());
  }
}

int EvaluateDiagnosis(const Scan& scan, const fs::path& path, double wrong_px, bool pairs) {
  auto d = ReadDiagnosisFile(path);
  if (!d.ok()) return Fail(d.error().message);
  auto ev = Evaluate(scan, *d, wrong_px);
  if (!ev.ok()) return Fail(ev.error().message);
  std::printf("%s", ev->ToText().c_str());
  if (pairs) PrintPairs(*d, *ev);
  return 0;
}

int EvaluateMap(const Scan& scan, const fs::path& path) {
  auto table = ReadPoseCsv(path);
  if (!table.ok()) return Fail(table.error().message);
  std::map<int, Affine2> poses;
  for (size_t k = 0; k < table->poses.size(); ++k) {
    if (table->poses[k]) poses.emplace(int(k), *table->poses[k]);
  }
  for (const auto& issue : table->issues) std::fprintf(stderr, "combwatch: %s: left out\n", issue.ToString().c_str());
  auto ev = EvaluatePoses(scan, poses);
  if (!ev.ok()) return Fail(ev.error().message);
  std::printf("%s", ev->ToText().c_str());
  return table->issues.empty() ? 0 : kExitInputDefects;
}

int Run(const EvaluateArgs& a) {
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  const fs::path diagnostics = fs::path(a.dir) / "diagnostics.json", poses = fs::path(a.dir) / "poses.csv";
  const bool has_diagnostics = fs::exists(diagnostics), has_poses = fs::exists(poses);
  if (!has_diagnostics && !has_poses) return Fail(a.dir + ": neither diagnostics.json nor poses.csv to evaluate");
  if (has_diagnostics) {
    const int rc = EvaluateDiagnosis(*scan, diagnostics, a.wrong_px, a.pairs);
    if (rc != 0) return rc;
  }
  if (has_poses) return EvaluateMap(*scan, poses);
  return 0;
}

}  // namespace

void AddEvaluateCommand(CLI::App& app, Subcommands& out) {
  Register<EvaluateArgs>(app, out, "evaluate", "Compare diagnose or map outputs with the scan's truth.csv", Bind, Run);
}

}  // namespace combwatch::cli
