// combwatch map: the full mapping job on a recorded scan (core/mapping,
// core/posegraph): poses.csv, edges.csv, report.json in --out.
#include <cstdio>
#include <memory>

#include "core/mapping/map_job.h"
#include "core/mosaic/mosaic.h"
#include "core/registration/abc.h"
#include "daemon/cli/cli_common.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct MapArgs {
  std::string scan, out;
  int threads = 0, intra_neighbours = MappingOptions{}.intra_neighbours,
      inter_neighbours = MappingOptions{}.inter_neighbours, cache_frames = MappingOptions{}.cache_frames;
  int solver_threads = GraphOptions{}.threads;
  double lambda_aff = GraphOptions{}.lambda_aff, odometry_sigma_px = GraphOptions{}.odometry_sigma_px,
         odometry_step_sigma_px = GraphOptions{}.odometry_step_sigma_px;
  std::string weights = "none";
  bool no_recovery = false, no_mosaic = false, quiet = false;
};

void Bind(CLI::App& c, MapArgs& a) {
  c.add_option("scan", a.scan, "Scan directory (combwatch-scan/1)")->required();
  c.add_option("--out", a.out, "Output directory (poses.csv, edges.csv, report.json)")->required();
  c.add_option("--threads", a.threads, "Registration threads (default: all cores)");
  c.add_option("--intra-neighbours", a.intra_neighbours, "N_r: pairs with the next N frames of the row")
      ->capture_default_str();
  c.add_option("--inter-neighbours", a.inter_neighbours, "N_i: pairs with the N nearest frames (by x) of each adjacent row")
      ->capture_default_str();
  c.add_option("--weights", a.weights, "Bee weighting from the scan's heatmaps: none | binary | distance")
      ->capture_default_str();
  c.add_option("--lambda-aff", a.lambda_aff, "Pose graph: scale/shear regularisation weight")->capture_default_str();
  c.add_option("--odometry-sigma", a.odometry_sigma_px, "Pose graph: odometry prior standard deviation (px)")
      ->capture_default_str();
  c.add_option("--odometry-step-sigma", a.odometry_step_sigma_px,
               "Pose graph: standard deviation (px) of the odometry step between consecutive frames, 0 = none")
      ->capture_default_str();
  c.add_option("--solver-threads", a.solver_threads, "Pose graph: Ceres threads")->capture_default_str();
  c.add_option("--cache-frames", a.cache_frames, "Prepared frames kept in memory (LRU)")->capture_default_str();
  c.add_flag("--no-recovery", a.no_recovery, "Do not try to recover inter-row pairs the KLT lost");
  c.add_flag("--no-mosaic", a.no_mosaic, "Do not write the Deep Zoom mosaic");
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
}

int Run(const MapArgs& a) {
  MapJobOptions o;
  o.mapping.threads = a.threads;
  o.mapping.intra_neighbours = a.intra_neighbours;
  o.mapping.inter_neighbours = a.inter_neighbours;
  o.mapping.cache_frames = a.cache_frames;
  o.graph.lambda_aff = a.lambda_aff;
  o.graph.odometry_sigma_px = a.odometry_sigma_px;
  o.graph.odometry_step_sigma_px = a.odometry_step_sigma_px;
  o.graph.threads = a.solver_threads;
  if (!ParseWeightScheme(a.weights, &o.mapping.weights.scheme)) return Fail("--weights must be none, binary or distance");
  // Recovery of lost inter-row pairs: the bee colony (core/registration/abc.h)
  // over a window of three cells, seeding the inter-row KLT; only a result
  // that passes the KLT's criterion, and is not ambiguous between two cells,
  // becomes an edge.
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  if (!a.no_recovery) {
    AbcOptions abc;
    constexpr double kCellMm = 5.4;  // worker cell width across flats (Apis mellifera)
    abc.cell_px = kCellMm * 1000.0 / scan->meta.pixel_size_um;
    std::string abc_why;
    if (!abc.IsValid(&abc_why)) return Fail("bee colony: " + abc_why);
    const KltOptions inter = o.mapping.inter_klt;
    o.mapping.recover = [abc, inter](const PreparedFrame& fi, const PreparedFrame& fj,
                                     const Affine2& start) -> std::optional<KltResult> {
      auto r = AbcRecover(fi, fj, start, abc, inter);
      if (!r.ok() || r->ambiguous || !r->klt.success) return std::nullopt;
      return r->klt;
    };
    o.mapping.recover_name = "abc";
  }
  std::string why;
  if (!o.IsValid(&why)) return Fail(why);

  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec) return Fail(a.out + ": " + ec.message());

  ProgressBar register_bar("register", a.quiet), solve_bar("solve", a.quiet), consistency_bar("consistency", a.quiet);
  auto result = RunMapping(*scan, o, [&](const std::string& stage, size_t done, size_t total) {
    if (stage == "register") register_bar(done, total);
    else if (stage == "solve") solve_bar(done, total);
    else consistency_bar(done, total);
  });
  if (!result.ok()) return Fail(result.error().message);
  const MapResult& r = *result;
  // The mosaic: optimised and odometry-only layers, later frames on top.
  std::optional<MosaicReport> mosaic;
  if (!a.no_mosaic) {
    MosaicLayer optimised{"mosaic", "optimised", std::vector<std::optional<Affine2>>(scan->frames.size())};
    MosaicLayer odometry{"odometry", "odometry only", std::vector<std::optional<Affine2>>(scan->frames.size())};
    for (size_t n = 0; n < r.graph.node_frame.size(); ++n) {
      optimised.poses[r.graph.node_frame[n]] = r.solution.poses[n];
      odometry.poses[r.graph.node_frame[n]] = r.graph.odometry[n];
    }
    MosaicOptions mo;
    auto viewer = FindViewerDir();
    if (viewer.ok()) mo.viewer_dir = *viewer;
    else mo.write_page = false;  // the tiles still get written; the page needs the viewer
    ProgressBar mosaic_bar("mosaic", a.quiet);
    auto m = WriteMosaic(*scan, {optimised, odometry}, mo, a.out, [&](size_t d, size_t t) { mosaic_bar(d, t); });
    if (!m.ok()) return Fail("mosaic: " + m.error().message);
    mosaic = *m;
    if (!viewer.ok()) std::fprintf(stderr, "combwatch: no index.html: %s\n", viewer.error().message.c_str());
  }

  const fs::path out(a.out);
  for (const auto& [name, text] : {std::pair<const char*, std::string>{"poses.csv", PosesCsv(*scan, r)},
                                   {"edges.csv", EdgesCsv(r)},
                                   {"report.json", MapReport(*scan, r, o).dump(1) + "\n"}}) {
    Status st = WriteText(out / name, text);
    if (!st.ok()) return Fail(st.error().message);
  }
  PrintIssues(r.issues);
  if (mosaic) PrintIssues(mosaic->issues);
  if (!a.quiet) {
    std::printf("frames %zu, nodes %zu, rows %zu\n", scan->frames.size(), r.graph.node_frame.size(),
                r.graph.rows.rows.size());
    std::printf("intra pairs %zu: %zu edges; inter pairs %zu: %zu edges (%zu recovered)\n", r.intra.candidates,
                r.intra.success, r.inter.candidates, r.inter.success, r.inter.recovered);
    std::printf("E (mean inter-row E_grad): odometry %s, optimised %s\n",
                r.e_odometry ? std::to_string(*r.e_odometry).c_str() : "n/a",
                r.e_optimised ? std::to_string(*r.e_optimised).c_str() : "n/a");
    std::printf("solve %.3f s (%d rounds, %d iterations); register %.1f s; total %.1f s\n", r.solve_seconds,
                r.solution.rounds, r.solution.iterations, r.register_seconds, r.total_seconds);
  }
  return r.issues.empty() && (!mosaic || mosaic->issues.empty()) ? 0 : kExitInputDefects;
}

}  // namespace

void AddMapCommand(CLI::App& app, Subcommands& out) {
  Register<MapArgs>(app, out, "map", "Map a scan: pairwise registration, pose graph, poses/edges/report", Bind, Run);
}

}  // namespace combwatch::cli
