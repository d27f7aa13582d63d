#include "core/mapping/map_job.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <sstream>

namespace combwatch {

bool MapJobOptions::IsValid(std::string* error) const {
  std::string why;
  if (!mapping.IsValid(&why)) { *error = "mapping: " + why; return false; }
  if (!graph.IsValid(&why)) { *error = "graph: " + why; return false; }
  return true;
}

Result<MapResult> RunMapping(const Scan& scan, const MapJobOptions& options, const MapStageProgress& progress) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"map options: " + why};
  const auto started = std::chrono::steady_clock::now();
  MappingProgress register_progress;
  if (progress) register_progress = [&progress](size_t done, size_t total) { progress("register", done, total); };
  auto graph = BuildMapGraph(scan, options.mapping, register_progress);
  if (!graph.ok()) return graph.error();
  auto out = SolveMapping(scan, options, std::move(graph).value(), progress);
  if (out.ok()) out->total_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return out;
}

Result<MapResult> SolveMapping(const Scan& scan, const MapJobOptions& options, MapGraph graph,
                               const MapStageProgress& progress) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"map options: " + why};
  const auto started = std::chrono::steady_clock::now();
  MapResult out;
  out.issues = scan.issues;

  auto stage = [&](const char* name) -> MappingProgress {
    if (!progress) return nullptr;
    return [&progress, name](size_t done, size_t total) { progress(name, done, total); };
  };

  out.graph = std::move(graph);
  out.register_seconds = out.graph.seconds;
  for (const auto& issue : out.graph.issues) out.issues.push_back(issue);

  std::vector<GraphEdge> edges;
  out.pair_edge.assign(out.graph.pairs.size(), -1);
  double e_sum = 0;
  size_t e_count = 0;
  for (size_t q = 0; q < out.graph.pairs.size(); ++q) {
    const MapPair& p = out.graph.pairs[q];
    MapCounts& c = p.kind == PairKind::kIntra ? out.intra : out.inter;
    ++c.candidates;
    c.registered += p.registered;
    c.recovery_tried += p.recovery_tried;
    c.recovered += !p.recovered_by.empty();
    if (p.kind == PairKind::kInter && p.registered) {
      e_sum += p.e_grad_odometry;
      ++e_count;
    }
    if (!p.success()) {
      c.failed += p.registered;
      continue;
    }
    ++c.success;
    out.pair_edge[q] = int(edges.size());
    edges.push_back({p.node_i, p.node_j, p.klt.T, 1.0, p.overlap_box});
  }
  if (e_count) out.e_odometry = e_sum / double(e_count);

  if (progress) progress("solve", 0, 1);
  auto solved = SolvePoseGraph(out.graph.odometry, edges, scan.meta.width, scan.meta.height, options.graph);
  if (!solved.ok()) return solved.error();
  out.solution = std::move(solved).value();
  out.solve_seconds = out.solution.seconds;
  if (progress) progress("solve", 1, 1);

  if (options.consistency) {
    // The registration measured odometry's E at full resolution over the
    // graph's own pairs; over another pair set or at another level, odometry's
    // E comes from the same pass as the map's.
    const bool other_pairs = options.mapping.consistency_neighbours >= 0 &&
                             options.mapping.consistency_neighbours != options.mapping.inter_neighbours;
    const bool baseline = other_pairs || options.mapping.consistency_level != 0;
    const ConsistencyResult after = MapConsistency(scan, out.graph, out.solution.poses, options.mapping,
                                                   stage("consistency"), baseline ? &out.graph.odometry : nullptr);
    if (baseline) out.e_odometry = after.e_baseline;
    out.e_optimised = after.e;
    out.e_pairs = after.pairs;
    out.e_level = after.level;
    out.consistency_seconds = after.seconds;
  }
  // Here without the registration; RunMapping's total includes it.
  out.total_seconds = out.register_seconds +
                      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return out;
}

namespace {

std::string Number(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.10g", v);
  return buf;
}

void AppendAffine(std::ostringstream& o, const Affine2& t) {
  o << Number(t.a) << ',' << Number(t.b) << ',' << Number(t.tx) << ',' << Number(t.c) << ',' << Number(t.d) << ','
    << Number(t.ty);
}

nlohmann::json CountsJson(const MapCounts& c) {
  return {{"candidates", c.candidates}, {"registered", c.registered}, {"success", c.success},
          {"failed", c.failed},         {"recovery_tried", c.recovery_tried}, {"recovered", c.recovered}};
}

nlohmann::json Optional(const std::optional<double>& v) { return v ? nlohmann::json(*v) : nlohmann::json(nullptr); }

}  // namespace

std::string PosesCsv(const Scan& scan, const MapResult& result) {
  std::ostringstream o;
  o << "index,a,b,tx,c,d,ty\n";
  for (size_t n = 0; n < result.solution.poses.size(); ++n) {
    o << scan.frames[result.graph.node_frame[n]].index << ',';
    AppendAffine(o, result.solution.poses[n]);
    o << '\n';
  }
  return o.str();
}

std::string EdgesCsv(const MapResult& result) {
  std::ostringstream o;
  o << "i,j,kind,success,iterations,e_grad,recovered_by,a,b,tx,c,d,ty,residual_px,occlusion,failure\n";
  for (size_t q = 0; q < result.graph.pairs.size(); ++q) {
    const MapPair& p = result.graph.pairs[q];
    o << p.i << ',' << p.j << ',' << PairKindName(p.kind) << ',' << (p.success() ? 1 : 0) << ',' << p.klt.iterations
      << ',' << Number(p.klt.e_grad) << ',' << p.recovered_by << ',';
    AppendAffine(o, p.klt.T);
    o << ',';
    if (result.pair_edge[q] >= 0) o << Number(result.solution.edge_residual_px[size_t(result.pair_edge[q])]);
    std::string failure = p.registered ? p.klt.failure : "frame not loaded";
    std::replace(failure.begin(), failure.end(), ',', ';');
    o << ',' << Number(p.occlusion) << ',' << failure << '\n';
  }
  return o.str();
}

nlohmann::json MapReport(const Scan& scan, const MapResult& r, const MapJobOptions& options) {
  nlohmann::json j;
  j["format"] = kMapFormat;
  j["scan_id"] = scan.meta.scan_id;
  {
    std::error_code ec;
    const std::filesystem::path dir = std::filesystem::absolute(scan.dir, ec);
    j["scan_dir"] = (ec ? scan.dir : dir).lexically_normal().string();  // where `combwatch fuse` finds the frames
  }
  j["frames"] = scan.frames.size();
  j["nodes"] = r.graph.node_frame.size();
  j["rows"] = r.graph.rows.rows.size();
  j["edges"] = {{"intra", CountsJson(r.intra)}, {"inter", CountsJson(r.inter)}, {"in_graph", r.solution.edge_residual_px.size()},
                {"inliers", r.solution.inliers},
                {"rejected", r.solution.rejected_count}};
  j["consistency"] = {{"e_odometry", Optional(r.e_odometry)},
                      {"e_optimised", Optional(r.e_optimised)},
                      {"inter_row_pairs", r.e_pairs},
                      {"pyramid_level", r.e_level},
                      {"improvement", r.e_odometry && r.e_optimised && *r.e_odometry > 0
                                          ? nlohmann::json(1.0 - *r.e_optimised / *r.e_odometry)
                                          : nlohmann::json(nullptr)}};
  j["solve"] = {{"seconds", r.solution.seconds},       {"rounds", r.solution.rounds},
                {"iterations", r.solution.iterations}, {"huber_px", r.solution.huber_px},
                {"initial_cost", r.solution.initial_cost}, {"final_cost", r.solution.final_cost},
                {"threads", options.graph.threads}};
  j["stages_seconds"] = {{"register", r.register_seconds},
                         {"prepare_cpu", r.graph.prepare_seconds},
                         {"solve", r.solve_seconds},
                         {"consistency", r.consistency_seconds},
                         {"total", r.total_seconds}};
  j["frames_prepared"] = r.graph.frames_prepared;
  j["planned_peak_frames"] = r.graph.planned_peak_frames;
  j["options"] = {{"intra_neighbours", options.mapping.intra_neighbours},
                  {"inter_neighbours", options.mapping.inter_neighbours},
                  {"weights", WeightSchemeName(options.mapping.weights.scheme)},
                  {"recovery", options.mapping.recover ? options.mapping.recover_name : std::string()},
                  {"lambda_aff", options.graph.lambda_aff},
                  {"lambda_rot", options.graph.lambda_rot},
                  {"odometry_sigma_px", options.graph.odometry_sigma_px},
                  {"odometry_step_sigma_px", options.graph.odometry_step_sigma_px},
                  {"consistency_neighbours", options.mapping.consistency_neighbours},
                  {"consistency_level", options.mapping.consistency_level},
                  {"cache_frames", options.mapping.cache_frames}};
  nlohmann::json issues = nlohmann::json::array();
  for (const auto& issue : r.issues) issues.push_back(issue.ToString());
  j["issues"] = issues;
  return j;
}

}  // namespace combwatch
