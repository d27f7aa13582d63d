// A synthetic serpentine pose graph with known truth, for the solver scaling
// benchmark and the pose-graph tests.
//
// rows x cols frames of width x height on a grid with steps step_x_px /
// step_y_px; true poses carry a small rotation, scale and shear per frame.
// Odometry = truth translation with a scale error along x, a random walk
// per row and white noise (the accumulated drift of a real gantry). Edges:
// intra-row pairs (k, k+1 .. k+intra_steps) and inter-row pairs to the
// inter_neighbours nearest frames of the next row, measured as truth plus
// Gaussian noise of noise_px at the corners; a share outlier_share of them is
// off by a whole comb cell (a KLT that snapped to a neighbouring cell).
// Stops adding edges at max_edges (0: no limit). Deterministic for a seed.
#pragma once

#include <cstdint>
#include <vector>

#include "core/affine.h"
#include "core/posegraph/pose_graph.h"

namespace combwatch::bench {

struct SyntheticGraphOptions {
  int rows = 20, cols = 450;
  int width = 1920, height = 1080;
  double step_x_px = 48, step_y_px = 864;
  int intra_steps = 2;
  int inter_neighbours = 2;
  size_t max_edges = 30000;
  double noise_px = 0.05;
  double outlier_share = 0.01;
  double outlier_px = 270;          // one comb cell at 20 um
  double odometry_scale_error = 0.003;
  double odometry_row_walk_px = 3;
  double odometry_noise_px = 0.5;
  uint64_t seed = 7;
};

struct SyntheticGraph {
  std::vector<Affine2> truth, odometry;
  std::vector<GraphEdge> edges;
  std::vector<bool> outlier;  // parallel to edges
};

SyntheticGraph MakeSyntheticGraph(const SyntheticGraphOptions& options);

// RMS over frames and the 9 grid points of poses against truth, both taken
// relative to node 0 (px).
double PoseRmsPx(const std::vector<Affine2>& poses, const std::vector<Affine2>& truth, int width, int height);

}  // namespace combwatch::bench
