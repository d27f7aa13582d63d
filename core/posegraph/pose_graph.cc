#include "core/posegraph/pose_graph.h"

#include <algorithm>
#include <array>
#include <chrono>
#include <cmath>
#include <memory>

#include <ceres/ceres.h>

namespace combwatch {
namespace {

// The 3x3 grid over a width x height frame, the reference points of an edge.
std::array<std::array<double, 2>, 9> Grid(int width, int height) {
  std::array<std::array<double, 2>, 9> g;
  for (int gy = 0; gy < 3; ++gy)
    for (int gx = 0; gx < 3; ++gx) g[size_t(gy * 3 + gx)] = {0.5 * gx * (width - 1), 0.5 * gy * (height - 1)};
  return g;
}

// Pose parameters in the row-major order [a, b, tx, c, d, ty].
void Apply(const double* p, double u, double v, double* x, double* y) {
  *x = p[0] * u + p[1] * v + p[2];
  *y = p[3] * u + p[4] * v + p[5];
}

// r_k = T_j p_k - T_i q_k with q_k = T_ij p_k fixed: linear in both poses, so
// the Jacobian is constant and written out.
class EdgeCost final : public ceres::SizedCostFunction<18, 6, 6> {
 public:
  // *sqrt_weight is read at every evaluation: the IRLS rounds change it.
  EdgeCost(const std::array<std::array<double, 2>, 9>& grid, const Affine2& T_ij, const double* sqrt_weight)
      : p_(grid), sqrt_weight_(sqrt_weight) {
    for (size_t k = 0; k < 9; ++k) T_ij.Apply(p_[k][0], p_[k][1], &q_[k][0], &q_[k][1]);
  }

  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    const double* ti = parameters[0];
    const double* tj = parameters[1];
    const double s_ = *sqrt_weight_;
    for (size_t k = 0; k < 9; ++k) {
      double xj, yj, xi, yi;
      Apply(tj, p_[k][0], p_[k][1], &xj, &yj);
      Apply(ti, q_[k][0], q_[k][1], &xi, &yi);
      residuals[2 * k] = s_ * (xj - xi);
      residuals[2 * k + 1] = s_ * (yj - yi);
    }
    if (!jacobians) return true;
    auto fill = [&, s_](double* J, const std::array<std::array<double, 2>, 9>& pts, double sign) {
      if (!J) return;
      std::fill(J, J + 18 * 6, 0.0);
      for (size_t k = 0; k < 9; ++k) {
        double* rx = J + (2 * k) * 6;
        double* ry = J + (2 * k + 1) * 6;
        rx[0] = sign * s_ * pts[k][0];
        rx[1] = sign * s_ * pts[k][1];
        rx[2] = sign * s_;
        ry[3] = sign * s_ * pts[k][0];
        ry[4] = sign * s_ * pts[k][1];
        ry[5] = sign * s_;
      }
    };
    fill(jacobians[0], q_, -1.0);
    fill(jacobians[1], p_, 1.0);
    return true;
  }

 private:
  std::array<std::array<double, 2>, 9> p_, q_;
  const double* sqrt_weight_;
};

// (T_i c - O_i c) / sigma at the image centre c.
class OdometryPriorCost final : public ceres::SizedCostFunction<2, 6> {
 public:
  OdometryPriorCost(const Affine2& odometry, double cu, double cv, double sigma_px)
      : cu_(cu), cv_(cv), inv_sigma_(1.0 / sigma_px) {
    odometry.Apply(cu, cv, &ox_, &oy_);
  }
  bool Evaluate(double const* const* parameters, double* residuals, double** jacobians) const override {
    double x, y;
    Apply(parameters[0], cu_, cv_, &x, &y);
    residuals[0] = inv_sigma_ * (x - ox_);
    residuals[1] = inv_sigma_ * (y - oy_);
    if (jacobians && jacobians[0]) {
      double* J = jacobians[0];
      std::fill(J, J + 12, 0.0);
      J[0] = inv_sigma_ * cu_;
      J[1] = inv_sigma_ * cv_;
      J[2] = inv_sigma_;
      J[6 + 3] = inv_sigma_ * cu_;
      J[6 + 4] = inv_sigma_ * cv_;
      J[6 + 5] = inv_sigma_;
    }
    return true;
  }

 private:
  double cu_, cv_, inv_sigma_, ox_ = 0, oy_ = 0;
};

// w * (A^T A - I): zero for every rotation, first order in scale and shear.
struct AffineRegulariser {
  double w;
  template <typename T>
  bool operator()(const T* p, T* r) const {
    r[0] = T(w) * (p[0] * p[0] + p[3] * p[3] - T(1));
    r[1] = T(w) * (p[1] * p[1] + p[4] * p[4] - T(1));
    r[2] = T(w) * (p[0] * p[1] + p[3] * p[4]);
    return true;
  }
};

// The change of rotation between consecutive frames, lambda_rot *
// half-diagonal * (angle_k - angle_{k-1}): the camera turns with the gantry,
// which hardly yaws from one frame to the next, so a turn between two frames
// must be paid for by the edges (see GraphOptions::lambda_rot).
struct RotationStep {
  double w;
  template <typename T>
  bool operator()(const T* p, const T* q, T* r) const {
    using std::atan2;
    r[0] = T(w) * (atan2(q[3] - q[1], q[0] + q[4]) - atan2(p[3] - p[1], p[0] + p[4]));
    return true;
  }
};

// Frame 0's pose with its translation and rotation held: of [a, b, tx, c,
// d, ty] it moves a, d and the symmetric part of b and c (b and c by the same
// amount), so tx, ty and c - b, the rotation's angle to first order, stay
// exactly as they start. A linear manifold: x + B delta.
class GaugeManifold final : public ceres::Manifold {
 public:
  int AmbientSize() const override { return 6; }
  int TangentSize() const override { return 3; }
  bool Plus(const double* x, const double* delta, double* x_plus_delta) const override {
    std::copy(x, x + 6, x_plus_delta);
    x_plus_delta[0] += delta[0];
    x_plus_delta[1] += delta[2];
    x_plus_delta[3] += delta[2];
    x_plus_delta[4] += delta[1];
    return true;
  }
  bool PlusJacobian(const double*, double* jacobian) const override {
    std::fill(jacobian, jacobian + 18, 0.0);  // row-major 6 x 3
    jacobian[0 * 3 + 0] = 1;
    jacobian[1 * 3 + 2] = 1;
    jacobian[3 * 3 + 2] = 1;
    jacobian[4 * 3 + 1] = 1;
    return true;
  }
  bool Minus(const double* y, const double* x, double* y_minus_x) const override {
    y_minus_x[0] = y[0] - x[0];
    y_minus_x[1] = y[4] - x[4];
    y_minus_x[2] = 0.5 * ((y[1] - x[1]) + (y[3] - x[3]));
    return true;
  }
  bool MinusJacobian(const double*, double* jacobian) const override {
    std::fill(jacobian, jacobian + 18, 0.0);  // row-major 3 x 6
    jacobian[0 * 6 + 0] = 1;
    jacobian[1 * 6 + 4] = 1;
    jacobian[2 * 6 + 1] = 0.5;
    jacobian[2 * 6 + 3] = 0.5;
    return true;
  }
};

std::array<std::array<double, 2>, 9> EdgeGrid(const GraphEdge& g, int width, int height) {
  if (!(g.region[2] > g.region[0] && g.region[3] > g.region[1])) return Grid(width, height);
  // A thin strip (the short side under a third of the long one) measures
  // little but its translation: on the sim drift preset the 60 px inter-row
  // strips had rotation errors up to 0.016 rad and y-scale errors of
  // 0.01-0.05, 1-4 px at the strip's ends, and the graph bent whole rows (a
  // 3-4 px drift by each row's end) to honour them. Such an edge constrains
  // the translation at the strip's centre only (its 9 points coincide);
  // the rotation between rows comes from the several strips along each row,
  // the scale and shear from the affine regulariser's common strain.
  const double gw = g.region[2] - g.region[0], gh = g.region[3] - g.region[1];
  const bool thin = gw < gh / 3 || gh < gw / 3;
  const double sx = thin ? 0.0 : 0.5 * gw, sy = thin ? 0.0 : 0.5 * gh;
  const double cx = 0.5 * (g.region[0] + g.region[2]), cy = 0.5 * (g.region[1] + g.region[3]);
  std::array<std::array<double, 2>, 9> out;
  for (int gy = 0; gy < 3; ++gy)
    for (int gx = 0; gx < 3; ++gx) out[size_t(gy * 3 + gx)] = {cx + (gx - 1) * sx, cy + (gy - 1) * sy};
  return out;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + long(m), v.end());
  return v[m];
}

}  // namespace

bool GraphOptions::IsValid(std::string* error) const {
  if (outer_rounds < 1 || outer_rounds > 100) { *error = "outer_rounds must be in 1..100"; return false; }
  if (max_iterations < 1 || max_iterations > 10000) { *error = "max_iterations must be in 1..10000"; return false; }
  if (!(huber_mad_factor > 0) || !std::isfinite(huber_mad_factor)) { *error = "huber_mad_factor must be > 0"; return false; }
  if (!(min_huber_px > 0) || !std::isfinite(min_huber_px)) { *error = "min_huber_px must be > 0"; return false; }
  if (!(lambda_aff >= 0) || !std::isfinite(lambda_aff)) { *error = "lambda_aff must be >= 0"; return false; }
  if (!(lambda_rot >= 0) || !std::isfinite(lambda_rot)) { *error = "lambda_rot must be >= 0"; return false; }
  if (!(odometry_sigma_px > 0) || !std::isfinite(odometry_sigma_px)) { *error = "odometry_sigma_px must be > 0"; return false; }
  if (!(odometry_step_sigma_px >= 0) || !std::isfinite(odometry_step_sigma_px)) {
    *error = "odometry_step_sigma_px must be >= 0";
    return false;
  }
  if (!(function_tolerance > 0 && function_tolerance < 1)) { *error = "function_tolerance must be in (0, 1)"; return false; }
  if (!(reject_factor >= 0) || !std::isfinite(reject_factor)) { *error = "reject_factor must be >= 0"; return false; }
  if (threads < 1 || threads > 256) { *error = "threads must be in 1..256"; return false; }
  return true;
}

namespace {
double EdgeResidual(const Affine2& pose_i, const Affine2& pose_j, const Affine2& T_ij,
                    const std::array<std::array<double, 2>, 9>& grid) {
  const Affine2 predicted = pose_i * T_ij;
  double ss = 0;
  for (const auto& p : grid) {
    double xj, yj, xi, yi;
    pose_j.Apply(p[0], p[1], &xj, &yj);
    predicted.Apply(p[0], p[1], &xi, &yi);
    ss += (xj - xi) * (xj - xi) + (yj - yi) * (yj - yi);
  }
  return std::sqrt(ss / 9.0);
}
}  // namespace

double EdgeResidualPx(const Affine2& pose_i, const Affine2& pose_j, const Affine2& T_ij, int width, int height) {
  return EdgeResidual(pose_i, pose_j, T_ij, Grid(width, height));
}

double RelativePoseErrorPx(const Affine2& estimate_0, const Affine2& estimate_k, const Affine2& truth_0,
                           const Affine2& truth_k, int width, int height) {
  const Affine2 p = estimate_0.Inverse() * estimate_k, q = truth_0.Inverse() * truth_k;
  double ss = 0;
  for (const auto& g : Grid(width, height)) {
    double xp, yp, xq, yq;
    p.Apply(g[0], g[1], &xp, &yp);
    q.Apply(g[0], g[1], &xq, &yq);
    ss += (xp - xq) * (xp - xq) + (yp - yq) * (yp - yq);
  }
  return std::sqrt(ss / 9.0);
}

Result<GraphSolution> SolvePoseGraph(const std::vector<Affine2>& odometry, const std::vector<GraphEdge>& edges,
                                     int width, int height, const GraphOptions& options,
                                     const std::vector<Affine2>* initial) {
  const auto started = std::chrono::steady_clock::now();
  std::string why;
  if (!options.IsValid(&why)) return Error{"graph options: " + why};
  if (width < 2 || height < 2) return Error{"pose graph: frame size must be at least 2 x 2"};
  if (odometry.empty()) return Error{"pose graph: no nodes"};
  if (initial && initial->size() != odometry.size()) return Error{"pose graph: initial poses do not match the nodes"};
  if (!ceres::IsSparseLinearAlgebraLibraryTypeAvailable(ceres::SUITE_SPARSE)) {
    return Error{"pose graph: this Ceres was built without SuiteSparse (SPARSE_NORMAL_CHOLESKY)"};
  }
  const int n = int(odometry.size());
  for (size_t e = 0; e < edges.size(); ++e) {
    const GraphEdge& g = edges[e];
    if (g.i < 0 || g.j < 0 || g.i >= n || g.j >= n || g.i == g.j) {
      return Error{"pose graph: edge " + std::to_string(e) + " (" + std::to_string(g.i) + ", " + std::to_string(g.j) +
                   ") names no valid pair of nodes"};
    }
    if (!(std::abs(g.T_ij.Determinant()) > 1e-6) || !std::isfinite(g.T_ij.tx) || !std::isfinite(g.T_ij.ty)) {
      return Error{"pose graph: edge " + std::to_string(e) + " has a singular or non-finite T_ij"};
    }
    if (!(g.weight > 0) || !std::isfinite(g.weight)) {
      return Error{"pose graph: edge " + std::to_string(e) + " has a weight that is not > 0"};
    }
  }

  std::vector<std::array<double, 6>> params(odometry.size());
  for (int k = 0; k < n; ++k) params[size_t(k)] = (initial ? (*initial)[size_t(k)] : odometry[size_t(k)]).ToArray();
  params[0] = odometry[0].ToArray();  // the gauge

  const double cu = 0.5 * (width - 1), cv = 0.5 * (height - 1);
  const double half_diagonal = std::hypot(cu, cv);

  // One problem for all rounds; only the edges' IRLS weights change. With
  // the weights fixed the problem is linear in the poses but for the small
  // regulariser, so each round's LM converges in a few Gauss-Newton steps
  // (a Huber loss inside Ceres instead took 30+ iterations per round on the
  // 9000-frame benchmark graph: its curvature correction changes every step).
  std::vector<double> sqrt_weight(edges.size(), 1.0);
  ceres::Problem problem;
  for (int k = 0; k < n; ++k) problem.AddParameterBlock(params[size_t(k)].data(), 6);
  for (size_t e = 0; e < edges.size(); ++e) {
    const GraphEdge& g = edges[e];
    problem.AddResidualBlock(new EdgeCost(EdgeGrid(g, width, height), g.T_ij, &sqrt_weight[e]), nullptr, params[size_t(g.i)].data(),
                             params[size_t(g.j)].data());
  }
  for (int k = 1; k < n; ++k) {
    problem.AddResidualBlock(new OdometryPriorCost(odometry[size_t(k)], cu, cv, options.odometry_sigma_px), nullptr,
                             params[size_t(k)].data());
  }
  if (options.lambda_aff > 0) {
    for (int k = 0; k < n; ++k) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<AffineRegulariser, 3, 6>(
                                   new AffineRegulariser{options.lambda_aff * half_diagonal}),
                               nullptr, params[size_t(k)].data());
    }
  }
  if (options.lambda_rot > 0) {
    for (int k = 1; k < n; ++k) {
      problem.AddResidualBlock(new ceres::AutoDiffCostFunction<RotationStep, 1, 6, 6>(
                                   new RotationStep{options.lambda_rot * half_diagonal}),
                               nullptr, params[size_t(k - 1)].data(), params[size_t(k)].data());
    }
  }
  const double step_sqrt_weight = options.odometry_step_sigma_px > 0 ? 1.0 / options.odometry_step_sigma_px : 0;
  if (step_sqrt_weight > 0) {
    const auto grid = Grid(width, height);
    for (int k = 1; k < n; ++k) {
      const Affine2 step = odometry[size_t(k - 1)].Inverse() * odometry[size_t(k)];
      problem.AddResidualBlock(new EdgeCost(grid, step, &step_sqrt_weight), nullptr, params[size_t(k - 1)].data(),
                               params[size_t(k)].data());
    }
  }
  // The gauge: frame 0's translation and rotation. Its scale and shear are
  // regularised like every frame's: they are the camera's, which jitters
  // from frame to frame (the sim's 3e-4), and holding frame 0's exactly at
  // the identity carried its own jitter into every pose of the map (1.9 px
  // over a 4640 px row of the sim drift preset at 4e-4). Without
  // regularisation (lambda_aff 0) the whole linear part is held.
  if (options.lambda_aff > 0) {
    problem.SetManifold(params[0].data(), new GaugeManifold);
  } else {
    problem.SetParameterBlockConstant(params[0].data());
  }

  ceres::Solver::Options solver;
  solver.linear_solver_type = ceres::SPARSE_NORMAL_CHOLESKY;
  solver.sparse_linear_algebra_library_type = ceres::SUITE_SPARSE;
  solver.minimizer_type = ceres::TRUST_REGION;
  solver.trust_region_strategy_type = ceres::LEVENBERG_MARQUARDT;
  // The graph is a long chain held by a weak prior: its low-frequency modes
  // are stiff only through the chain, and LM's diagonal damping would crawl
  // along them. Start (and allow) a huge trust region, so steps are
  // Gauss-Newton unless a step fails to decrease the cost.
  solver.initial_trust_region_radius = 1e12;
  solver.max_trust_region_radius = 1e16;
  solver.max_num_iterations = options.max_iterations;
  solver.function_tolerance = options.function_tolerance;
  solver.num_threads = options.threads;
  solver.logging_type = ceres::SILENT;
  solver.minimizer_progress_to_stdout = false;

  GraphSolution out;
  auto residuals_now = [&]() {
    std::vector<double> r(edges.size());
    for (size_t e = 0; e < edges.size(); ++e) {
      const GraphEdge& g = edges[e];
      r[e] = EdgeResidual(Affine2::FromArray(params[size_t(g.i)]), Affine2::FromArray(params[size_t(g.j)]), g.T_ij,
                          EdgeGrid(g, width, height));
    }
    return r;
  };

  // IRLS over the edges not rejected: the threshold from their residuals,
  // Huber's weight (1 inside the threshold, threshold / e outside) for one
  // LM solve per round, until the threshold moves by under 1 %.
  std::vector<bool> rejected(edges.size(), false);
  auto irls = [&]() -> Status {
    double last_threshold = -1;
    for (int round = 0; round < options.outer_rounds; ++round) {
      const std::vector<double> r = residuals_now();
      std::vector<double> active;
      for (size_t e = 0; e < r.size(); ++e)
        if (!rejected[e]) active.push_back(r[e]);
      const double med = Median(active);
      for (double& v : active) v = std::abs(v - med);
      const double mad = Median(active);
      const double threshold = std::max(options.min_huber_px, med + options.huber_mad_factor * 1.4826 * mad);
      if (last_threshold > 0 && std::abs(threshold - last_threshold) <= 0.01 * last_threshold) break;
      last_threshold = threshold;
      for (size_t e = 0; e < edges.size(); ++e) {
        const double w = rejected[e] ? 0.0 : r[e] <= threshold ? 1.0 : threshold / r[e];
        sqrt_weight[e] = std::sqrt(w * edges[e].weight);
      }
      out.huber_px.push_back(threshold);
      ceres::Solver::Summary summary;
      ceres::Solve(solver, &problem, &summary);
      if (summary.termination_type == ceres::FAILURE) return Error{"pose graph: Ceres failed: " + summary.message};
      if (out.rounds == 0) out.initial_cost = summary.initial_cost;
      out.final_cost = summary.final_cost;
      out.iterations += int(summary.iterations.size()) - 1;
      ++out.rounds;
    }
    return {};
  };
  if (Status st = irls(); !st.ok()) return st.error();
  // Gross outliers: Huber still pulls on them with a constant force, and a
  // wrong pair hundreds of px off (a recovery that snapped to the wrong
  // cells) bent the scan's weakly held global scale and shear by 1e-3 on the
  // sim drift preset. Edges beyond reject_factor thresholds leave the graph
  // and the IRLS runs again without them.
  if (options.reject_factor > 0 && !out.huber_px.empty()) {
    const double limit = options.reject_factor * out.huber_px.back();
    const std::vector<double> r = residuals_now();
    size_t newly = 0;
    for (size_t e = 0; e < edges.size(); ++e)
      if (r[e] > limit) rejected[e] = true, ++newly;
    if (newly > 0)
      if (Status st = irls(); !st.ok()) return st.error();
  }
  out.rejected = rejected;
  out.rejected_count = size_t(std::count(rejected.begin(), rejected.end(), true));

  out.poses.resize(size_t(n));
  for (int k = 0; k < n; ++k) out.poses[size_t(k)] = Affine2::FromArray(params[size_t(k)]);
  out.edge_residual_px = residuals_now();
  const double last = out.huber_px.empty() ? options.min_huber_px : out.huber_px.back();
  for (size_t e = 0; e < edges.size(); ++e) out.inliers += !rejected[e] && out.edge_residual_px[e] <= last;
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return out;
}

}  // namespace combwatch
