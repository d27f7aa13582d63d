// The mapping job behind `combwatch map`: graph construction and pairwise
// registration (map_graph.h), the pose graph (core/posegraph), the map
// consistency E before and after, and the outputs' contents.
//
// Outputs (the caller writes them; see docs/mapping.md):
//   poses.csv   header `index,a,b,tx,c,d,ty` (truth.csv's columns), one row
//               per mapped frame (frames.csv index), the optimised pose;
//   edges.csv   header `i,j,kind,success,iterations,e_grad,recovered_by,a,b,
//               tx,c,d,ty,residual_px,occlusion,failure`: every candidate pair, T its
//               measured T_ij (the last iterate when it failed), residual_px
//               the edge's RMS residual under the optimised poses (empty for
//               a pair that is no edge), failure the KLT's reason (commas
//               replaced by semicolons);
//   report.json format `combwatch-map/1`: edge counts by kind and outcome,
//               E before (odometry) and after (optimised), the solve, per-
//               stage times.
#pragma once

#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/mapping/map_graph.h"
#include "core/posegraph/pose_graph.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

inline constexpr const char* kMapFormat = "combwatch-map/1";

struct MapJobOptions {
  MappingOptions mapping;
  GraphOptions graph;
  bool consistency = true;  // compute E after the solve (a second pass over the inter-row pairs)

  bool IsValid(std::string* error) const;
};

// Per-stage progress: stage is "register", "solve" or "consistency".
using MapStageProgress = std::function<void(const std::string& stage, size_t done, size_t total)>;

struct MapCounts {
  size_t candidates = 0, registered = 0, success = 0, failed = 0;
  size_t recovery_tried = 0, recovered = 0;
};

struct MapResult {
  MapGraph graph;
  GraphSolution solution;
  std::vector<int> pair_edge;              // per pair: its index in the graph's edges, -1 if none
  std::optional<double> e_odometry, e_optimised;
  size_t e_pairs = 0;
  int e_level = 0;  // the pyramid level E was measured at
  MapCounts intra, inter;
  double register_seconds = 0, solve_seconds = 0, consistency_seconds = 0, total_seconds = 0;
  std::vector<ScanIssue> issues;           // the scan's and the frames'
};

// The whole job in this process: BuildMapGraph, then SolveMapping.
Result<MapResult> RunMapping(const Scan& scan, const MapJobOptions& options,
                             const MapStageProgress& progress = nullptr);

// Everything after the registration: the edges from the registered
// candidates of `graph` (BuildMapGraph's, or MergeChunkFiles's from the
// chunks of the Slurm backend), the pose graph, E before and after. The
// same graph gives the same result whichever way it was registered.
Result<MapResult> SolveMapping(const Scan& scan, const MapJobOptions& options, MapGraph graph,
                               const MapStageProgress& progress = nullptr);

std::string PosesCsv(const Scan& scan, const MapResult& result);
std::string EdgesCsv(const MapResult& result);
nlohmann::json MapReport(const Scan& scan, const MapResult& result, const MapJobOptions& options);


}  // namespace combwatch
