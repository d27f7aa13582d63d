// combwatch report: the operator's page of one scan (diagnostics/report).
#include <cstdio>

#include "core/io/atomic_file.h"
#include "daemon/cli/cli_common.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/history/history.h"
#include "diagnostics/report/report.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct ReportArgs {
  std::string scan, diag_dir, map_dir, history, out;
  int trend = 30;
};

void Bind(CLI::App& c, ReportArgs& a) {
  c.add_option("scan", a.scan, "Scan directory")->required();
  c.add_option("diag_dir", a.diag_dir, "Directory holding the scan's diagnostics.json (combwatch diagnose)")->required();
  c.add_option("--map", a.map_dir, "Map directory (combwatch map): footprints from its poses.csv, a link to its mosaic");
  c.add_option("--history", a.history, "combwatchd's history.db: the trend of this robot and side, the recorded verdict");
  c.add_option("--trend", a.trend, "Scans in the trend")->capture_default_str()->check(CLI::Range(1, 10000));
  c.add_option("--out", a.out, "Output directory (index.html, uplot/, diagnostics.json)")->required();
}

int Run(const ReportArgs& a) {
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  const fs::path diag_path = fs::path(a.diag_dir) / "diagnostics.json";
  auto diagnosis = ReadDiagnosisFile(diag_path);
  if (!diagnosis.ok()) return Fail(diagnosis.error().message);
  if (diagnosis->scan_id != scan->meta.scan_id)
    return Fail(diag_path.string() + ": the diagnosis of scan " + diagnosis->scan_id + ", not of " + scan->meta.scan_id);

  ReportInputs inputs;
  inputs.row_change_fraction = DiagnoseOptions{}.row_change_fraction;
  inputs.scan = &*scan;
  inputs.diagnosis = &*diagnosis;
  bool defects = false;
  if (!a.map_dir.empty()) {
    const fs::path poses = fs::path(a.map_dir) / "poses.csv";
    auto table = ReadPoseCsv(poses);
    if (!table.ok()) return Fail(table.error().message);
    for (const auto& issue : table->issues) std::fprintf(stderr, "combwatch: %s: left out\n", issue.ToString().c_str());
    defects = !table->issues.empty();
    inputs.map_poses = table->poses;
    inputs.map_label = "the map's poses.csv";
    if (fs::exists(fs::path(a.map_dir) / "index.html"))
      inputs.mosaic_href = fs::relative(fs::absolute(a.map_dir) / "index.html", fs::absolute(a.out)).string();
    auto preview = ReadMosaicPreview(a.map_dir);
    if (!preview.ok()) {
      std::fprintf(stderr, "combwatch: %s: the comb is drawn without the mosaic\n", preview.error().message.c_str());
      defects = true;
    } else {
      inputs.preview = *preview;
    }
  }
  if (!a.history.empty()) {
    auto db = HistoryDb::Open(a.history, {.read_only = true});
    if (!db.ok()) return Fail(db.error().message);
    HistoryQuery q;
    q.robot = scan->meta.robot;
    q.side = scan->meta.side;
    q.last = a.trend;
    q.complete_with_summary = true;
    // The trend up to this scan: a report made later does not show the future.
    auto own = (*db)->FindScan(scan->meta.scan_id);
    if (!own.ok()) return Fail(own.error().message);
    if (*own) {
      q.to_ns = (*own)->end_ns;
      if (!(*own)->health.empty()) inputs.recorded_health = (*own)->health;
    }
    auto rows = (*db)->Scans(q);
    if (!rows.ok()) return Fail(rows.error().message);
    for (const ScanRecord& r : *rows) inputs.trend.push_back(TrendPointOf(r.scan_id, r.end_ns, r.summary, r.worst_health));
  }
  auto plots = FindWebLibrary("uplot", "uPlot.iife.min.js");
  if (!plots.ok()) return Fail(plots.error().message);
  std::vector<std::string> warnings;
  if (Status st = WriteReport(inputs, a.out, *plots, &warnings); !st) return Fail(st.error().message);
  for (const std::string& w : warnings) std::fprintf(stderr, "combwatch: %s\n", w.c_str());
  defects = defects || !warnings.empty();
  // The page links diagnostics.json beside it: the file that was drawn.
  if (Status st = CopyFileAtomically(diag_path, fs::path(a.out) / "diagnostics.json"); !st)
    return Fail(st.error().message);
  std::printf("%s\n", (fs::path(a.out) / "index.html").string().c_str());
  return defects ? kExitInputDefects : 0;
}

}  // namespace

void AddReportCommand(CLI::App& app, Subcommands& out) {
  Register<ReportArgs>(app, out, "report", "Write the operator's page of a scan: its measurements on the comb, drift, affine, distributions, verdict, trend", Bind, Run);
}

}  // namespace combwatch::cli
