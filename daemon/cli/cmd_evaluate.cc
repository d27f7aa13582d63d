// combwatch evaluate: compare outputs with the scan's truth.csv.
#include <cstdio>
#include <fstream>

#include "daemon/cli/cli_common.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/evaluate.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct EvaluateArgs {
  std::string scan, dir;
  double wrong_px = 1.0;
};

void Bind(CLI::App& c, EvaluateArgs& a) {
  c.add_option("scan", a.scan, "Scan directory with truth.csv")->required();
  c.add_option("dir", a.dir, "Directory holding diagnostics.json")->required();
  c.add_option("--wrong-px", a.wrong_px, "Error above which an accepted pair counts as wrong")->capture_default_str();
}

int Run(const EvaluateArgs& a) {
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

}  // namespace

void AddEvaluateCommand(CLI::App& app, Subcommands& out) {
  Register<EvaluateArgs>(app, out, "evaluate", "Compare diagnose outputs with the scan's truth.csv", Bind, Run);
}

}  // namespace combwatch::cli
