// Pose-graph optimisation of a scan's frame poses (Ceres).
//
// Unknowns: one 2D affine per node (image px -> world px, the pose of
// SCAN_FORMAT.md). The gauge: node 0's translation and rotation are held at
// its odometry pose; its scale and shear are regularised like every node's
// (with lambda_aff 0 its whole pose is held). Each edge (i, j, T_ij) measured by registration contributes the 18
// residuals of a 3x3 grid p_k over its region of frame j (corners, edge
// midpoints, centre; the whole frame unless the edge names the part of j it
// overlaps i in: a thin inter-row strip determines T_ij well only there,
// and extrapolated to the far corners its affine part was off by 1-2.5 px on
// the sim small scan, where it is within 0.1 px across the strip; a region
// whose short side is under a third of its long side puts all 9 points at
// its centre, so the edge constrains the translation there only):
//     r_k = T_j p_k - T_i T_ij p_k        (world px)
// zero when the poses agree with the measurement; an edge's residual e is
// the RMS of |r_k| over the 9 points (px). Robust loss: Huber on e, the
// threshold re-estimated before every outer round from the current e of all
// edges (median(e) + huber_mad_factor * 1.4826 * MAD(e), at least
// min_huber_px), and each edge weighted by Huber's IRLS weight (1 within
// the threshold, threshold / e beyond) for one Levenberg-Marquardt solve with
// SPARSE_NORMAL_CHOLESKY (SuiteSparse): IRLS over Ceres's LM, stopping early
// once the threshold moves by under 1 %; then edges beyond reject_factor
// thresholds are rejected and the IRLS runs again without them. Affine
// regularisation: per node, lambda_aff * half-diagonal *
// (A^T A - I) (3 residuals), zero for any rotation, so it penalises scale and
// shear only, never rotation or translation. Rotation step prior: per
// consecutive pair of nodes (k-1, k), lambda_rot * half-diagonal * the
// difference of their rotation angles (1 residual). Odometry prior: per node,
// (T_i c - O_i c) / odometry_sigma_px at the image centre c, weak next to
// the edges' 1 px, so a node that lost all visual edges stays where odometry
// puts it and the problem is never singular. Odometry step prior: per
// consecutive pair of nodes (k-1, k), the edge residual of the odometry's
// relative pose O_{k-1}^-1 O_k over the whole frame, divided by
// odometry_step_sigma_px. The gantry's step between two frames is accurate
// where its absolute position has drifted, so a frame that lost every
// visual edge (a bee carpet) is placed by its neighbours' optimised poses
// and the odometry steps to them, instead of at its drifted absolute
// odometry (20 px off on the sim drift preset); next to the visual edges'
// 1 px the step prior is negligible (a 1.3 px step error biases an edge by
// 1.3 / sigma^2 = 0.0005 px at 50 px).
//
// Deterministic for given inputs and threads.
#pragma once

#include <array>
#include <string>
#include <vector>

#include "core/affine.h"
#include "core/result.h"

namespace combwatch {

struct GraphOptions {
  int outer_rounds = 8;              // IRLS rounds (threshold and weights re-estimated before each)
  int max_iterations = 10;           // LM iterations per round
  double huber_mad_factor = 3.0;     // threshold = median + factor * 1.4826 * MAD of edge residual norms
  double min_huber_px = 0.1;         // the threshold never drops below this (px, edge RMS residual)
  // After the IRLS, edges whose residual exceeds reject_factor x the last
  // threshold are rejected and the IRLS runs again without them; 0 = never.
  double reject_factor = 10;
  double lambda_aff = 1.0;           // scale/shear regularisation weight (1: a corner px costs like an edge px)
  // Rotation step regularisation between consecutive frames (1: a turn that
  // moves the frame's corner by 1 px costs like an edge px; 0: none). Under
  // the BeesBook 2015 carpet, inter-row edges the bees pulled 5-20 px off were
  // met by turning frames 0.01-0.035 rad about their strips, away from the
  // frame centre: map RMS 34.1 px, 12.5 with this prior (docs/mapping.md).
  double lambda_rot = 1.0;
  // The odometry prior's standard deviation against the edges' 1 px. It must
  // be far above the drift the edges correct: the map departs from odometry
  // by tens of px over a row, and a prior of 200 px pulled a 10 x 200-frame
  // synthetic graph 3 px off the truth where 1e4 px leaves 0.002 px
  // (bench/mapping/graph_bench, zero-noise edges).
  double odometry_sigma_px = 1e4;
  double odometry_step_sigma_px = 50;  // 0: no step prior
  double function_tolerance = 1e-7;  // LM stop, relative cost change
  int threads = 1;                   // Ceres threads (Jacobian evaluation and factorisation)

  bool IsValid(std::string* error) const;
};

struct GraphEdge {
  int i = 0, j = 0;  // node indices, 0 <= i, j < nodes, i != j
  Affine2 T_ij;      // measured, pixels of j -> pixels of i
  double weight = 1.0;  // multiplies the squared residuals (> 0)
  // Grid region in frame j pixels [u0, v0, u1, v1]; empty (u1 <= u0) = the whole frame.
  std::array<double, 4> region{0, 0, 0, 0};
};

struct GraphSolution {
  std::vector<Affine2> poses;          // per node
  std::vector<double> edge_residual_px;  // per edge: RMS over the 9 grid points under `poses`
  std::vector<double> huber_px;        // threshold used in each round
  size_t inliers = 0;                  // edges not rejected whose final residual is within the last threshold
  std::vector<bool> rejected;          // per edge: left out as a gross outlier (reject_factor)
  size_t rejected_count = 0;
  int rounds = 0, iterations = 0;      // outer rounds run, LM iterations over all rounds
  double initial_cost = 0, final_cost = 0;  // Ceres cost of the first and last round
  double seconds = 0;                  // wall time of the whole solve
};

// odometry: one pose per node (the prior and the start unless `initial` is
// given). width, height: the frame size the grid spans. Errors: invalid
// options, an edge naming a node out of range or itself, a singular T_ij,
// Ceres without SuiteSparse.
Result<GraphSolution> SolvePoseGraph(const std::vector<Affine2>& odometry, const std::vector<GraphEdge>& edges,
                                     int width, int height, const GraphOptions& options,
                                     const std::vector<Affine2>* initial = nullptr);

// RMS over the 3x3 grid of frame j of T_j p - T_i T_ij p (px): how far two
// poses disagree with one measured pair.
double EdgeResidualPx(const Affine2& pose_i, const Affine2& pose_j, const Affine2& T_ij, int width, int height);

// Pose error of one frame relative to frame 0, the map's gauge: the RMS over
// the 3x3 grid of (P_0^-1 P_k) p - (Q_0^-1 Q_k) p for estimated poses P and
// true poses Q (px, in frame 0's pixels).
double RelativePoseErrorPx(const Affine2& estimate_0, const Affine2& estimate_k, const Affine2& truth_0,
                           const Affine2& truth_k, int width, int height);

}  // namespace combwatch
