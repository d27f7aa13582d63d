// Graph construction of the mapping job: nodes, candidate pairs, parallel
// pairwise registration, recovery of lost inter-row pairs.
//
// Nodes: the positioned frames (capture order) with their odometry poses
// (pure translations, SCAN_FORMAT.md); node 0 is the first positioned frame.
// Rows: AssignRows (core/scan/rows.h), the same rows the diagnostics use.
// Candidate pairs (i earlier than j in capture order):
//   intra: each frame with the next 1..intra_neighbours frames of its row
//          (so every frame has N_r neighbours left and right);
//   inter: for two adjacent rows, each frame with the inter_neighbours
//          frames of the other row nearest to it in odometry x (the union
//          over both rows, so a frame pairs with N_i frames above and N_i
//          below), when their odometry footprints intersect.
// Each pair is registered with the core KLT from the odometry prediction
// (intra_klt: 1 level; inter_klt: 3 levels, the wider basin across rows).
// An inter-row pair the KLT lost goes to the injected `recover` hook (the
// bee colony, core/registration/abc.h) when one is set; its result counts
// only if it passes the core's criterion (result.success). Only successful
// pairs become pose-graph edges; every candidate is reported.
//
// Memory: frames are prepared (contrast, pyramid, gradients) on demand into
// a cache of cache_frames entries shared by the worker threads. The pairs are
// registered in a planned order (SchedulePairs: band by band, row by row or
// column by column, whichever keeps fewer frames alive), and the cache keeps
// each frame from its first use to its last, evicting, when full, the frame
// needed again furthest ahead. When the plan's frames fit, every frame is
// prepared exactly once; peak memory is about (cache_frames + 2 x threads)
// prepared frames, whatever the scan's length. A frame that does not load
// becomes an issue and loses its pairs, nothing else.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "core/affine.h"
#include "core/image/preprocess.h"
#include "core/registration/klt.h"
#include "core/registration/weights.h"
#include "core/result.h"
#include "core/scan/rows.h"
#include "core/scan/scan.h"
#include "core/enum_names.h"

namespace combwatch {

// Recovery of a lost inter-row pair: frames as prepared for inter_klt, the
// odometry start T_ij. Returns the registration it found (success set by
// the core's criterion), or nullopt when it has none.
using RecoveryHook =
    std::function<std::optional<KltResult>(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& start)>;

// done/total of the current stage; called from worker threads under a lock.
using MappingProgress = std::function<void(size_t done, size_t total)>;

struct MappingOptions {
  int intra_neighbours = 1;   // N_r
  int inter_neighbours = 2;   // N_i, 0 = no inter-row pairs
  // The inter-row pairs E is taken over (MapConsistency): those of N_i =
  // consistency_neighbours; -1 = the graph's own. A fixed set compares maps
  // made with different N_i (bench/thesis_tables.py).
  int consistency_neighbours = -1;
  // The pyramid level E is measured at: 0 = full resolution (the thesis's
  // figure), 1 = half. Each frame is halved before it is prepared, so the
  // pass decodes every frame once and prepares and compares a quarter of the
  // pixels. Level 1 against level 0 on the same maps: docs/mapping.md.
  int consistency_level = 1;
  double row_change_fraction = 0.3;  // as in the diagnostics
  // The edges keep the textbook predicted error and its limits (0.5 px
  // intra-row as the diagnostics had it, 3 px across rows): the pose graph
  // weighs edges robustly, and the diagnostics' stricter cluster-robust
  // figure (0.4 px) cost the BeesBook 2016 640x360 map 16 intra- and 27
  // inter-row edges and raised its pose RMS from 1.07 to 1.77 px.
  KltOptions intra_klt = [] {
    KltOptions k;
    k.levels = 1;
    k.robust_covariance = false;
    k.max_predicted_error_px = 0.5;
    return k;
  }();
  // Across rows the overlap is a thin strip (20 % of the height on the sim
  // layouts): the affine is poorly conditioned there and the KLT converges
  // slowly. With 50 iterations 20 of the 34 inter-row pairs of the sim small
  // scan ran out of budget at E_grad 0.07-0.4. The same strip leaves the
  // affine's far corners loose (the KLT's predicted error is over the whole
  // frame), so the guard is 3 px there: the pose graph uses an inter-row
  // edge only over its overlap (GraphEdge::region), where it is tight.
  KltOptions inter_klt = [] {
    KltOptions k;
    k.levels = 3;
    k.max_iterations = 200;
    k.max_predicted_error_px = 3.0;
    k.robust_covariance = false;
    return k;
  }();
  PreprocessOptions preprocess;      // levels >= both KLTs' levels
  // Pixel weights from the scan's heatmaps/ (when it has them); heatmaps
  // always give the pairs' occlusion. kNone: the KLT's model-free weighting
  // only, the diagnostics' default.
  WeightOptions weights = {WeightScheme::kNone};
  RecoveryHook recover;              // empty: no recovery
  std::string recover_name = "abc";  // what edges.csv names as recovered_by
  int threads = 0;                   // 0: all cores
  int cache_frames = 16;             // prepared frames kept (FrameCache, map_graph.cc)

  bool IsValid(std::string* error) const;
};

enum class PairKind { kIntra, kInter };
inline constexpr EnumName<PairKind> kPairKindNames[] = {{PairKind::kIntra, "intra"}, {PairKind::kInter, "inter"}};
constexpr std::span<const EnumName<PairKind>> EnumNames(PairKind) { return kPairKindNames; }
inline const char* PairKindName(PairKind v) { return NameOf(v); }

struct MapPair {
  int i = 0, j = 0;            // frames.csv indices
  int node_i = 0, node_j = 0;  // node indices
  PairKind kind = PairKind::kIntra;
  KltResult klt;               // the result that counts (the recovery's when it recovered the pair)
  bool registered = false;     // both frames loaded and the KLT ran
  bool recovery_tried = false;
  std::string recovered_by;    // recover_name when the hook recovered the pair, else empty
  Affine2 T_odometry;          // the start
  double e_grad_odometry = 1.0;  // E_grad under the odometry T_ij (prior weights)
  double occlusion = 0;        // heatmap share of the overlap, or the KLT's changed share
  // Bounding box [u0, v0, u1, v1] in frame j of the part T_ij maps inside
  // frame i (the pose graph's grid region), from the measured T when successful.
  std::array<double, 4> overlap_box{0, 0, 0, 0};
  bool success() const { return registered && klt.success; }
};

struct MapGraph {
  RowAssignment rows;
  std::vector<size_t> node_frame;   // node -> position in scan.frames
  std::vector<int> frame_node;      // position in scan.frames -> node, -1 if not a node
  std::vector<Affine2> odometry;    // per node
  std::vector<MapPair> pairs;       // every candidate, in processing order
  std::vector<ScanIssue> issues;    // frames that did not load or have no position
  size_t frames_prepared = 0;       // preparations (a frame evicted and needed again counts twice)
  size_t planned_peak_frames = 0;   // the most frames the registration's planned order kept alive at once
  double prepare_seconds = 0;       // summed over threads
  double seconds = 0;               // wall time
};

// Bounding box in frame j (w x h) of the pixels T_ij maps inside frame i,
// sampled on a 16-px lattice; all zero when they do not overlap.
std::array<double, 4> OverlapBox(const Affine2& T_ij, int width, int height);

// Sets options->recover to the bee colony (core/registration/abc.h) over a
// window of three worker cells (5.4 mm across flats, at the scan's pixel
// size), seeding options->inter_klt; only a result that passes the KLT's
// criterion, and is not ambiguous between two cells, becomes an edge. Its
// seed is AbcOptions' fixed one for every pair, so a pair's recovery never
// depends on the thread or chunk it ran in.
Status UseBeeColonyRecovery(const ScanMeta& meta, MappingOptions* options);

// Builds the graph and registers every candidate pair (see file comment):
// BuildCandidatePairs, then RegisterCandidatePairs over all of them.
// Fails only on invalid options or a scan without positioned frames.
Result<MapGraph> BuildMapGraph(const Scan& scan, const MappingOptions& options,
                               const MappingProgress& progress = nullptr);

// The graph with every candidate pair, none registered yet. The candidate
// order depends only on the scan and the options (never on threads), so a
// range [begin, end) of `pairs` names the same pairs in every process: the
// chunks of the Slurm backend (map_chunks.h) are such ranges.
Result<MapGraph> BuildCandidatePairs(const Scan& scan, const MappingOptions& options);

// Registers graph->pairs[begin, end) in place on options.threads threads.
// Every per-pair result depends on the pair alone (its two frames, its
// odometry start, the options; the recovery hook must be deterministic too,
// as the bee colony is with its fixed seed), never on the thread, the range
// or which pairs ran before, so a pair registered in any chunk equals the
// one BuildMapGraph registers. Appends frames that do not load to
// graph->issues; adds to frames_prepared, prepare_seconds and seconds.
Status RegisterCandidatePairs(const Scan& scan, const MappingOptions& options, MapGraph* graph, size_t begin,
                              size_t end, const MappingProgress& progress = nullptr);

// Frames the planned order of graph.pairs[begin, end) keeps alive at once
// (first use to last): a cache_frames of at least this many prepares every
// frame exactly once.
size_t PlannedPeakFrames(const MapGraph& graph, size_t begin, size_t end);

// The thesis's map consistency metric E: mean E_grad (GradientError, core
// KLT) over the inter-row candidate pairs whose frames load, under the
// relative transforms the per-node `poses` imply (T_ij = P_i^-1 P_j), at
// pyramid level options.consistency_level.
// nullopt when there is no inter-row pair.
// With `baseline` (per-node poses too, usually the odometry), its E over the
// same pairs and level comes from the same pass over the frames.
struct ConsistencyResult {
  std::optional<double> e, e_baseline;
  size_t pairs = 0;
  int level = 0;
  double seconds = 0;
};
ConsistencyResult MapConsistency(const Scan& scan, const MapGraph& graph, const std::vector<Affine2>& poses,
                                 const MappingOptions& options, const MappingProgress& progress = nullptr,
                                 const std::vector<Affine2>* baseline = nullptr);

}  // namespace combwatch
