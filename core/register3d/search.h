// The global search of the scant-overlap registration: a food source (or a GA
// individual) is the vector [u_x, u_y, u_z, l_x, l_y, l_z, theta, t_x, t_z]
// (the upper and lower corners of a cut box in the model's frame and a planar
// pose: rotation theta in radians about y, then translation [t_x, 0, t_z])
// together with its overlap count a_o.
//
// Cost of a source: the scene points (already sifted and quantised) are moved
// by the pose and looked up in the model's GcpGrid; a_o counts the supported
// ones (below). e is one of
//   consensus (CostOptions::consensus, what Register3d uses):
//     e = 1 + (w * contradicted - supported) / N, see CostOptions;
//   mean distance (the first version): the mean truncated point-to-plane
//     residual over all N scene points, those outside the box at the
//     truncation; a_o = points in the box below inlier_distance.
// Either way, with a_th = `min_overlap` and d1 = `sensor_range` (the paper's
// piecewise penalty):
//   a_o >= a_th:      cost = e
//   0 < a_o < a_th:   cost = e + d1 * (a_th - a_o) / a_th
//   a_o = 0:          cost = 2 * d1
// so any source with enough overlap beats any without, and among those
// without, more overlap wins.
//
// Both searches stay inside `SearchBounds` (per component lower/upper limits),
// start from a population that includes `seed` (the predicted source), keep
// the best source ever seen (elitism) and are deterministic for a given seed.
#pragma once

#include <array>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

#include "core/register3d/gcp.h"

namespace combwatch::register3d {

inline constexpr int kSourceDims = 9;
using SourceVector = std::array<double, kSourceDims>;  // u_x u_y u_z l_x l_y l_z theta t_x t_z

struct FoodSource {
  SourceVector x{};
  size_t overlap = 0;  // a_o
  double cost = 0;
};

// Rotation theta about y, then translation [tx, 0, tz]: p -> R_y(theta) p + t.
Eigen::Isometry3d PlanarPose(double theta_rad, double tx, double tz);

struct CostOptions {
  double inlier_distance = 0;  // a scene point closer than this counts towards a_o; > 0
  size_t min_overlap = 1;      // a_th
  double sensor_range = 0;     // d1: the sensor's maximum range, in the clouds' units; > 0
  // Consensus instead of the mean distance: e = 1 + (w contradicted - supported) / N.
  // With a and t a point's distance along and across the model's normal
  // (GcpGrid::Residual): supported when a < inlier_distance and t < one cell
  // (and inside the box); contradicted when a >= inlier_distance within the
  // grid's reach (anywhere: the box cannot hide misfit); no evidence when no
  // model point is within reach, or when it lies on the model's plane past its
  // edge (a small, t over a cell): the model never saw there.
  bool consensus = false;
  double contradiction_weight = 1;  // a contradicted point outweighs this many supported ones
  bool IsValid(std::string* error) const;
};

class OverlapCost {
 public:
  // Keeps references: grid and scene must outlive the cost.
  OverlapCost(const GcpGrid& grid, const std::vector<Eigen::Vector3f>& scene, const CostOptions& options)
      : grid_(grid), scene_(scene), options_(options) {}
  // Fills source->cost and source->overlap.
  void Evaluate(FoodSource* source) const;
  size_t evaluations() const { return evaluations_; }
  // Multiplies the inlier distance (graduated schedules, AbcOptions::inlier_start_scale);
  // never below 1 x, never so wide that the reach cannot contradict.
  void SetInlierScale(double scale) const { inlier_scale_ = scale; }

 private:
  const GcpGrid& grid_;
  const std::vector<Eigen::Vector3f>& scene_;
  CostOptions options_;
  mutable size_t evaluations_ = 0;
  mutable double inlier_scale_ = 1;
};

struct SearchBounds {
  SourceVector lower{}, upper{};
  // Keeps each box corner's lower bound below the upper one and x inside the bounds.
  void Clamp(SourceVector* x) const;
  bool IsValid(std::string* error) const;
};

struct SearchResult {
  FoodSource best;
  int iterations = 0;      // cycles (ABC) or generations (GA) run
  size_t evaluations = 0;  // cost evaluations
  // The final food sources (ABC) or individuals (GA), lowest cost first: the
  // candidates Register3d verifies (Register3dOptions::verify_candidates).
  std::vector<FoodSource> population;
};

struct AbcOptions {
  int population = 50;  // colony size: population/2 food sources, as many employed bees and onlookers
  int cycles = 25;
  int trial_limit = 0;  // a source not improved for this many trials is abandoned; 0 = population/2 * dims / 2
  // This share of the initial sources sits at the seed with theta evenly over
  // its bounds (the rest but the seed itself random).
  double theta_grid_share = 0;
  // Graduated inlier distance: the first quarter of the cycles use the cost's
  // inlier distance times this, the second quarter times its square root, the
  // rest the distance itself (the population is re-evaluated at each change).
  // 1 = off.
  double inlier_start_scale = 1;
  uint64_t seed = 1;
  bool IsValid(std::string* error) const;
};

// Artificial bee colony (Karaboga): employed bees move v_ij = x_ij + phi (x_ij - x_kj),
// phi uniform in [-1, 1], on one random component j towards a random other source k,
// keeping the better; onlookers do the same on sources drawn with probability
// fit_i / sum(fit) where fit = 1 / (1 + cost); scouts replace sources that exceeded
// the trial limit with random ones (never the best so far).
SearchResult AbcSearch(const OverlapCost& cost, const SearchBounds& bounds, const SourceVector& seed, const AbcOptions& options);

struct GaOptions {
  int population = 50;
  int generations = 100;
  double crossover_rate = 0.9;  // per pair, BLX-alpha
  double blend_alpha = 0.5;
  double mutation_rate = 0.15;  // per gene; Gaussian with sigma = mutation_sigma * range
  double mutation_sigma = 0.1;
  int tournament = 3;
  int elite = 2;
  double theta_grid_share = 0;  // as AbcOptions::theta_grid_share
  double inlier_start_scale = 1;  // as AbcOptions::inlier_start_scale, over generations
  uint64_t seed = 1;
  bool IsValid(std::string* error) const;
};

// Real-coded genetic algorithm on the same cost (the paper's GCP/GA baseline):
// tournament selection, blend crossover, Gaussian mutation, `elite` best kept.
SearchResult GaSearch(const OverlapCost& cost, const SearchBounds& bounds, const SourceVector& seed, const GaOptions& options);

}  // namespace combwatch::register3d
