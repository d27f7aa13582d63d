#include "core/register3d/register3d.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <random>
#include <utility>

#include <Eigen/Eigenvalues>

namespace combwatch::register3d {
namespace {

constexpr double kPi = 3.14159265358979323846;

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

std::vector<Eigen::Vector3f> Finite(const pointcloud::PointCloud& c) { return pointcloud::RemoveNonFinite(c).points; }

void Bounds(const std::vector<Eigen::Vector3f>& pts, Eigen::Vector3f* lo, Eigen::Vector3f* hi) {
  *lo = Eigen::Vector3f::Constant(std::numeric_limits<float>::infinity());
  *hi = -*lo;
  for (const auto& p : pts) { *lo = lo->cwiseMin(p); *hi = hi->cwiseMax(p); }
}

float Quantile(std::vector<float> v, double q) {
  const size_t k = std::min(v.size() - 1, static_cast<size_t>(q * (v.size() - 1)));
  std::nth_element(v.begin(), v.begin() + k, v.end());
  return v[k];
}

bool Inside(const Eigen::Vector3f& p, const Eigen::Vector3f& lo, const Eigen::Vector3f& hi) {
  return (p.array() >= lo.array()).all() && (p.array() <= hi.array()).all();
}

void Subsample(std::vector<Eigen::Vector3f>* pts, size_t max_points, std::mt19937_64& rng) {
  if (pts->size() <= max_points) return;
  std::shuffle(pts->begin(), pts->end(), rng);
  pts->resize(max_points);
}

std::vector<Eigen::Vector3f> Transformed(const std::vector<Eigen::Vector3f>& pts, const Eigen::Matrix4d& T) {
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  std::vector<Eigen::Vector3f> out;
  out.reserve(pts.size());
  for (const auto& p : pts) out.push_back(R * p + t);
  return out;
}

// The fine ICP from a start on some scene points, scored by FullConsensus on
// all sifted scene points (the verification's inlier distance, cell, reach).
struct Scorer {
  const ModelIndex& index;
  const std::vector<Eigen::Vector3f>& model_normals;
  const std::vector<Eigen::Vector3f>& scene;  // all sifted scene points
  const IcpOptions& icp;
  double inlier_distance, cell, reach;

  ConsensusCount Score(const Eigen::Matrix4d& T) const {
    return FullConsensus(index, model_normals, scene, T, inlier_distance, cell, reach);
  }
  std::pair<Eigen::Matrix4d, ConsensusCount> Fit(const std::vector<Eigen::Vector3f>& points,
                                                 const Eigen::Matrix4d& start) const {
    const IcpResult r = Icp(index, points, start, icp, &model_normals);
    return {r.transform, Score(r.transform)};
  }
};

// The planar point-to-plane information of the scene points moved by T that
// pair with a model point within `reach`: the sum of J J^T, J = [(c x n)_y /
// r, n_x, n_z], c about the pairs' centroid, r their RMS radius in x-z (so
// the rotation is measured in the points' displacement, like the
// translations).
struct PlanarInfo {
  Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  double radius = 0;
  size_t pairs = 0;
};

// With `along`, also the pairs' along-normal residuals (where the normal is not zero).
PlanarInfo PlanarInformation(const ModelIndex& index, const std::vector<Eigen::Vector3f>& model_normals,
                             const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T, double reach,
                             std::vector<float>* along = nullptr) {
  PlanarInfo out;
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  const double reach2 = reach * reach;
  std::vector<Eigen::Vector3d> paired, normals;
  for (const auto& p : scene) {
    const Eigen::Vector3f q = R * p + t;
    size_t i;
    float d2;
    if (index.Nearest(q, &i, &d2, static_cast<float>(reach2)) && d2 <= reach2 && model_normals[i].allFinite()) {
      paired.push_back(q.cast<double>());
      normals.push_back(model_normals[i].cast<double>());
      if (along && model_normals[i].squaredNorm() > 0) along->push_back(std::abs(model_normals[i].dot(q - index.points()[i])));
    }
  }
  out.pairs = paired.size();
  if (paired.empty()) return out;
  for (const auto& q : paired) out.mean += q;
  out.mean /= paired.size();
  double r2 = 0;
  for (const auto& q : paired) r2 += (q - out.mean).x() * (q - out.mean).x() + (q - out.mean).z() * (q - out.mean).z();
  out.radius = std::sqrt(r2 / paired.size());
  if (!(out.radius > 0)) return out;
  for (size_t i = 0; i < paired.size(); ++i) {
    const Eigen::Vector3d c = paired[i] - out.mean, n = normals[i];
    const Eigen::Vector3d J(c.cross(n).y() / out.radius, n.x(), n.z());
    out.info += J * J.transpose();
  }
  return out;
}

// The offset that moves the pairs of `pi` by s along v, a direction in its
// (rotation x radius, x, z) space: a turn about y through their centroid, then
// a translation in x-z.
Eigen::Matrix4d AlongInformationAxis(const PlanarInfo& pi, const Eigen::Vector3d& v, double s) {
  const Eigen::Matrix3d Ry = Eigen::AngleAxisd(s * v(0) / pi.radius, Eigen::Vector3d::UnitY()).toRotationMatrix();
  Eigen::Matrix4d off = Eigen::Matrix4d::Identity();
  off.topLeftCorner<3, 3>() = Ry;
  off.topRightCorner<3, 1>() = pi.mean - Ry * pi.mean + Eigen::Vector3d(s * v(1), 0, s * v(2));
  return off;
}

// Restarts along the weakest directions of a fitted pose's planar
// point-to-plane information (Register3dOptions::weak_restarts), from `start`
// scoring start_score: the best-scoring pose reached.
struct RestartResult {
  Eigen::Matrix4d best;
  double score;            // its FullConsensus score
  int tried = 0, won = 0;  // ICPs run, rounds that replaced the best
  std::vector<Eigen::Matrix4d> reached;  // every restart's end that met the model (the verdict's alternatives)
};

RestartResult WeakRestarts(const Scorer& scorer, const std::vector<Eigen::Vector3f>& sub, const Eigen::Matrix4d& start,
                           double start_score, const Register3dOptions& o) {
  RestartResult out{start, start_score, 0, 0, {}};
  Eigen::Matrix4d& best = out.best;
  for (int round = 0; o.weak_restarts > 0 && round < o.weak_rounds; ++round) {
    const PlanarInfo pi = PlanarInformation(scorer.index, scorer.model_normals, sub, best, scorer.icp.min_correspondence_distance);
    if (pi.pairs < 10 || !(pi.radius > 0)) break;
    const Eigen::Matrix3d axes = Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d>(pi.info).eigenvectors();
    const double step = (o.weak_step_cells > 0 ? o.weak_step_cells : o.truncation_cells) * scorer.cell;
    bool improved = false;
    Eigen::Matrix4d round_best = best;
    for (int a = 0; a < o.weak_axes; ++a) {
      for (int k = -o.weak_restarts; k <= o.weak_restarts; ++k) {
        if (k == 0) continue;
        const auto [fitted, c] = scorer.Fit(sub, AlongInformationAxis(pi, axes.col(a), k * step) * best);
        ++out.tried;
        // A pose where the scene meets no model surface scores 0, better than
        // a contradicted one: never a winner, nor an alternative.
        if (c.supported < o.reliability.min_supported) continue;
        out.reached.push_back(fitted);
        if (c.score < out.score) {
          out.score = c.score;
          round_best = fitted;
          improved = true;
        }
      }
    }
    if (!improved) break;
    best = round_best;
    ++out.won;
  }
  return out;
}

// The RMS distance between the points moved by A and by B.
double RmsMoved(const std::vector<Eigen::Vector3f>& points, const Eigen::Matrix4d& A, const Eigen::Matrix4d& B) {
  const Eigen::Matrix3f Ra = A.topLeftCorner<3, 3>().cast<float>(), Rb = B.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f ta = A.topRightCorner<3, 1>().cast<float>(), tb = B.topRightCorner<3, 1>().cast<float>();
  double moved2 = 0;
  for (const auto& p : points) moved2 += ((Ra * p + ta) - (Rb * p + tb)).squaredNorm();
  return std::sqrt(moved2 / std::max<size_t>(1, points.size()));
}

// What the verdict weighs a pose T with (rectified frames).
struct VerdictInputs {
  const Scorer& scorer;  // the verification's: 1-sigma inlier distance, all sifted scene points
  const Scorer& judge;   // the same at verdict_sigmas sigmas
  const std::vector<Eigen::Vector3f>& sub;  // the verification's subsample (distinctness)
  const std::vector<Eigen::Matrix4d>& alternatives;  // the verified candidates' fits and the restarts' ends
  const Eigen::Matrix4d& predicted;
  double sigma;  // a true pair's along-normal residual sigma
  double extent;  // the model's
  size_t scene_in_box, scene_points;
  bool local_only;  // --method icp: no alternative was searched
  const ReliabilityLimits& limits;
};

// What the verdict weighed its ambiguity with (the polish refits from it).
struct VerdictDetail {
  int strongest = -1;                      // the alternative with the most net support, -1: none distinct
  bool weighed_at_verdict_sigmas = false;  // its net support was counted at verdict_sigmas, not 1 sigma
};

// The verdict on T (Reliability), or the no-overlap error.
Result<Reliability> Verdict(const VerdictInputs& in, const Eigen::Matrix4d& T, VerdictDetail* detail) {
  const std::vector<Eigen::Vector3f>& scene = in.scorer.scene;
  const ReliabilityLimits& L = in.limits;
  Reliability v;
  const Scorer& judge = in.judge;
  if (detail) *detail = VerdictDetail{};
  const ConsensusCount c = judge.Score(T);
  v.supported = c.supported;
  v.contradicted = c.contradicted;
  if (c.supported < L.min_supported) {
    const ConsensusCount at_prediction = judge.Score(in.predicted);
    return Error{"register3d: no overlap found: at the best pose only " + std::to_string(c.supported) + " of " +
                 std::to_string(scene.size()) + " sifted scene points lie on the model's surface (at the prediction " +
                 std::to_string(at_prediction.supported) + "); check the predicted motion and that the scans share surface"};
  }
  v.overlap_share = static_cast<double>(c.supported) / scene.size() * in.scene_in_box / std::max<size_t>(1, in.scene_points);
  // The final pairs (within the fine ICP's last correspondence distance):
  // their residuals along the model's normals and their planar information.
  std::vector<float> along;
  const PlanarInfo pi =
      PlanarInformation(in.scorer.index, in.scorer.model_normals, scene, T, in.scorer.icp.min_correspondence_distance, &along);
  v.residual_ratio = along.empty() ? std::numeric_limits<double>::infinity() : Quantile(along, 0.5) / (0.6745 * in.sigma);
  v.pairs = pi.pairs;
  const double net = -c.score;  // (supported - contradicted) / N at the result, verdict_sigmas
  // Slides and alternatives are weighed by the verification's own net
  // support (1 residual sigma), which a misfit of a fraction of a cell
  // changes; where noise makes it negative at the result (noise alone
  // contradicts 32% of true pairs at 1 sigma), by the verdict's.
  const double fine_net = -in.scorer.Score(T).score;
  const Scorer& weigher = fine_net > 0 ? in.scorer : judge;
  const double weigher_net = fine_net > 0 ? fine_net : net;
  if (detail) detail->weighed_at_verdict_sigmas = !(fine_net > 0);
  if (pi.pairs >= 3 && pi.radius > 0) {
    const Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(pi.info);
    const double hi = eig.eigenvalues()(2), lo = std::max(0.0, eig.eigenvalues()(0));
    v.condition = hi > 0 ? std::sqrt(lo / hi) : 0;
    // Slides along each eigenvector, about the pairs' centroid.
    const double step = L.slide_cells * in.scorer.cell;
    for (int a = 0; a < 3; ++a) {
      const Eigen::Vector3d e = eig.eigenvectors().col(a);
      for (double sign : {-1.0, 1.0}) {
        const Eigen::Matrix4d moved = AlongInformationAxis(pi, e, sign * step) * T;
        const double kept = weigher_net > 0 ? -weigher.Score(moved).score / weigher_net : 1;
        if ((a == 0 && sign < 0) || kept > v.slide_support) {
          v.slide_support = kept;
          for (int k = 0; k < 3; ++k) v.weakest_direction[k] = e(k);
        }
      }
    }
  } else {
    v.slide_support = 1;
  }
  // The best distinct alternative.
  for (size_t k = 0; weigher_net > 0 && k < in.alternatives.size(); ++k) {
    const Eigen::Matrix4d& pose = in.alternatives[k];
    if (RmsMoved(in.sub, T, pose) <= L.distinct_cells * in.scorer.cell) continue;
    const double share = -weigher.Score(pose).score / weigher_net;
    if (share > v.ambiguity) {
      v.ambiguity = share;
      if (detail) detail->strongest = static_cast<int>(k);
    }
  }
  // Rotation angle and translation distance are the same in the rectified
  // frames as in the input ones (one rotation applied to both poses).
  TransformError(T, in.predicted, &v.from_prediction_deg, &v.from_prediction_distance);
  char buf[200];
  std::string why;
  auto add = [&](const std::string& m) { why += (why.empty() ? "" : "; ") + m; };
  const double reach_deg = L.prediction_error_deg + L.prediction_slack_deg,
               reach_t = L.prediction_error_distance + L.prediction_slack_fraction * in.extent;
  const bool beyond_deg = L.prediction_error_deg > 0 && v.from_prediction_deg > reach_deg;
  const bool beyond_t = L.prediction_error_distance > 0 && v.from_prediction_distance > reach_t;
  if (beyond_deg || beyond_t) {
    std::snprintf(buf, sizeof buf,
                  "contradicts the prediction: %.3g deg and %.3g away from it (its stated error with a right result's own: "
                  "%.3g deg, %.3g)",
                  v.from_prediction_deg, v.from_prediction_distance, reach_deg, reach_t);
    add(buf);
  }
  if (net <= 0) add("more of the overlap contradicts the result than supports it");
  // A local fit has no alternative to weigh: it cannot tell its basin from the right one.
  if (in.local_only) add("not searched: --method icp weighs no alternative pose");
  if (v.overlap_share < L.min_overlap_share) {
    std::snprintf(buf, sizeof buf, "only %.1f%% of the scene overlaps the model (limit %.1f%%)", 100 * v.overlap_share,
                  100 * L.min_overlap_share);
    add(buf);
  }
  if (!(v.residual_ratio <= L.max_residual_ratio)) {
    std::snprintf(buf, sizeof buf, "residual %.2f x the sensor noise (limit %.2f)", v.residual_ratio, L.max_residual_ratio);
    add(buf);
  }
  if (v.ambiguity > L.max_ambiguity) {
    std::snprintf(buf, sizeof buf, "ambiguous: a distinct pose scores %.0f%% of the result (limit %.0f%%)", 100 * v.ambiguity,
                  100 * L.max_ambiguity);
    add(buf);
  }
  if (v.slide_support > L.max_slide_support || v.condition < L.min_condition) {
    std::snprintf(buf, sizeof buf,
                  "weakly constrained: a %.0f-cell slide keeps %.0f%% of the support (limit %.0f%%), condition %.3f (limit %.3f)",
                  L.slide_cells, 100 * v.slide_support, 100 * L.max_slide_support, v.condition, L.min_condition);
    add(buf);
  }
  v.reliable = why.empty();
  v.reason = why;
  return v;
}

// What every search round works with (rectified frames); none of it
// changes between rounds.
struct RoundInputs {
  const Register3dOptions& o;
  const GcpGrid& grid;
  const std::vector<Eigen::Vector3f>& quant_scene;
  const CostOptions& cost;
  const SearchBounds& bounds;
  const SourceVector& seed;    // the prediction as a source
  const Eigen::Matrix4d& predicted;
  double radius;               // half the box's diagonal: rotation differences as displacements
  const Scorer& scorer;        // the verification's (1 sigma, all sifted scene points)
  const std::vector<Eigen::Vector3f>& sub;  // the verification's subsample
  const Eigen::Matrix4d& to_input;     // R^-1: back to the input frames (the candidates' record)
  const Eigen::Matrix4d& rectify;      // R
};

// A round's winner.
struct RoundResult {
  IcpResult icp;                // its fit on all sifted scene points
  Eigen::Matrix4d start = Eigen::Matrix4d::Identity();  // the search pose it came from
  double fine = 0;              // icp's FullConsensus score at 1 sigma
  int rank = 0;                 // its index among the round's candidates
  int restarts_won = 0;         // restart rounds that replaced it
  double verified = 0, restart = 0;  // its verification and restart scores
  SearchResult found;           // the round's search
  int verified_count = 0;       // candidates the fine ICP ran from
};

// One search round (Register3dOptions::search_rounds): the global search
// from the round's own seed, the fine ICP from its distinct candidates (the
// verification), the weak-axis restarts and the winner's ICP on all sifted
// scene points. The round's candidates join rep->candidates, its fits and
// restart ends *alternatives (what the verdict weighs the result against).
RoundResult SearchRound(const RoundInputs& in, int round, Register3dReport* rep, std::vector<Eigen::Matrix4d>* alternatives) {
  const Register3dOptions& o = in.o;
  const Scorer& scorer = in.scorer;
  auto t0 = std::chrono::steady_clock::now();
  RoundResult out;
  std::vector<Eigen::Matrix4d> starts = {in.predicted};
  std::vector<FoodSource> picked;  // the sources the starts came from (none for kIcp)
  if (o.method != Method::kIcp) {
    const OverlapCost cost(in.grid, in.quant_scene, in.cost);
    // Each round searches from its own seed, far from the next run's.
    const uint64_t round_seed_step = 0x9E3779B97F4A7C15ull * static_cast<uint64_t>(round);
    AbcOptions abc = o.abc;
    GaOptions ga = o.ga;
    abc.seed += round_seed_step;
    ga.seed += round_seed_step;
    out.found = o.method == Method::kAbc ? AbcSearch(cost, in.bounds, in.seed, abc) : GaSearch(cost, in.bounds, in.seed, ga);
    rep->evaluations += out.found.evaluations;
    // The verify_candidates best distinct poses, best first (found.best is first).
    picked = {out.found.best};
    auto distinct = [&](const SourceVector& x) {
      return std::all_of(picked.begin(), picked.end(), [&](const FoodSource& g) {
        return std::abs(x[6] - g.x[6]) * in.radius > rep->cell_size || std::hypot(x[7] - g.x[7], x[8] - g.x[8]) > rep->cell_size;
      });
    };
    for (const FoodSource& f : out.found.population) {
      if (static_cast<int>(picked.size()) >= o.verify_candidates) break;
      if (distinct(f.x)) picked.push_back(f);
    }
    // The prediction itself is a candidate too: the fine ICP from it (what
    // --method icp does) can be right where the search's population is not,
    // and the verification's score decides between them.
    if (o.verify_prediction && o.verify_candidates > 1 && distinct(in.seed)) {
      FoodSource predicted_source;
      predicted_source.x = in.seed;
      cost.Evaluate(&predicted_source);
      picked.push_back(predicted_source);
    }
    starts.clear();
    for (const FoodSource& f : picked) starts.push_back(PlanarPose(f.x[6], f.x[7], f.x[8]).matrix());
  }
  rep->seconds.global += Seconds(t0);

  t0 = std::chrono::steady_clock::now();
  std::vector<std::pair<double, Eigen::Matrix4d>> fits;  // (score, pose)
  out.start = starts.front();
  if (starts.size() == 1) {
    out.icp = Icp(scorer.index, scorer.scene, out.start, scorer.icp, &scorer.model_normals);
    out.fine = scorer.Score(out.icp.transform).score;
  } else {
    Eigen::Matrix4d best = out.start;
    for (size_t k = 0; k < starts.size(); ++k) {
      const auto [fitted, c] = scorer.Fit(in.sub, starts[k]);
      rep->candidates.push_back({in.to_input * starts[k] * in.rectify, in.to_input * fitted * in.rectify, picked[k].cost,
                                 c.supported, c.contradicted, c.score, round});
      // A fit that meets no model surface scores 0, better than a
      // contradicted one; it ranks below every fit with support.
      const double rank_score = c.supported >= o.reliability.min_supported ? c.score : 2;
      fits.push_back({rank_score, fitted});
      if (k == 0 || rank_score < fits[out.rank].first) {
        out.verified = c.score;
        out.rank = static_cast<int>(k);
        out.start = starts[k];
      }
    }
    std::stable_sort(fits.begin(), fits.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
    for (size_t k = 0; k < fits.size() && static_cast<int>(k) < o.restart_candidates; ++k) {
      const RestartResult r = WeakRestarts(scorer, in.sub, fits[k].second, fits[k].first, o);
      rep->weak_tried += r.tried;
      if (o.restart_alternatives) alternatives->insert(alternatives->end(), r.reached.begin(), r.reached.end());
      if (k == 0 || r.score < out.restart) {
        best = r.best;
        out.restarts_won = r.won;
        out.restart = r.score;
      }
    }
    // The winner's ICP on all sifted scene points, kept only if it scores
    // better than where it started (restart_score, on the same points): on
    // all points it can slide along the weakly constrained direction the
    // restarts just searched.
    out.icp = Icp(scorer.index, scorer.scene, best, scorer.icp, &scorer.model_normals);
    out.fine = scorer.Score(out.icp.transform).score;
    if (out.restart < out.fine) {
      out.icp.transform = best;
      ClosestPointStats(scorer.index, scorer.scene, best, scorer.icp.min_correspondence_distance, &out.icp.pairs, &out.icp.rms);
      out.fine = out.restart;  // best's score on the same points
    }
  }
  for (const auto& f : fits) alternatives->push_back(f.second);
  out.verified_count = static_cast<int>(starts.size());
  rep->seconds.icp += Seconds(t0);
  return out;
}

}  // namespace

IcpOptions FineIcpOptions(const Register3dOptions& o, double cell) {
  IcpOptions io;
  io.max_iterations = o.icp_max_iterations;
  io.max_correspondence_distance = o.truncation_cells * cell;
  io.min_correspondence_distance = o.icp_final_cells * cell;
  io.trimmed = o.icp_trimmed;
  io.trim_lambda = o.icp_trim_lambda;
  io.point_to_plane = o.icp_point_to_plane;
  io.planar = o.icp_planar;
  return io;
}

bool Register3dOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& m) { *error = "register3d: " + m; return false; };
  if (!(max_tilt_deg >= 0 && max_tilt_deg <= 90)) return fail("max_tilt_deg must be in [0, 90]");
  if (!(theta_range_deg >= 0 && theta_range_deg <= 180)) return fail("theta_range_deg must be in [0, 180]");
  if (!(translation_range_fraction > 0)) return fail("translation_range_fraction must be > 0");
  if (!(y_trim_fraction >= 0 && y_trim_fraction < 0.5)) return fail("y_trim_fraction must be in [0, 0.5)");
  if (!(box_range_fraction >= 0)) return fail("box_range_fraction must be >= 0");
  if (max_sifted_points < 10) return fail("max_sifted_points must be >= 10");
  if (!(cell_fraction > 0 && cell_fraction < 1)) return fail("cell_fraction must be in (0, 1)");
  if (!(truncation_cells >= 1)) return fail("truncation_cells must be >= 1");
  if (!(inlier_cells > 0 && inlier_cells <= truncation_cells)) return fail("inlier_cells must be in (0, truncation_cells]");
  if (!(inlier_sigmas >= 0)) return fail("inlier_sigmas must be >= 0");
  if (!(contradiction_weight >= 0)) return fail("contradiction_weight must be >= 0");
  if (normal_neighbours < 3) return fail("normal_neighbours must be >= 3");
  if (!(icp_final_cells > 0 && icp_final_cells <= truncation_cells)) return fail("icp_final_cells must be in (0, truncation_cells]");
  if (!(min_overlap_fraction > 0 && min_overlap_fraction <= 1)) return fail("min_overlap_fraction must be in (0, 1]");
  if (sensor_range < 0) return fail("sensor_range must be >= 0");
  if (icp_max_iterations < 1) return fail("icp_max_iterations must be >= 1");
  if (verify_candidates < 1) return fail("verify_candidates must be >= 1");
  if (verify_points < 10) return fail("verify_points must be >= 10");
  if (weak_axes < 1 || weak_axes > 3) return fail("weak_axes must be in [1, 3]");
  if (search_rounds < 1 || min_search_rounds < 1 || min_search_rounds > search_rounds)
    return fail("search_rounds must be >= 1 and min_search_rounds in [1, search_rounds]");
  if (max_polish < 0) return fail("max_polish must be >= 0");
  if (restart_candidates < 1) return fail("restart_candidates must be >= 1");
  if (weak_restarts < 0 || weak_rounds < 0 || !(weak_step_cells >= 0)) return fail("weak_restarts, weak_rounds, weak_step_cells must be >= 0");
  if (!(verify_inlier_sigmas >= 0 && verify_floor_cells > 0)) return fail("verify_inlier_sigmas must be >= 0 and verify_floor_cells > 0");
  if (!(icp_trim_lambda >= 0)) return fail("icp_trim_lambda must be >= 0");
  std::string why;
  if (!reliability.IsValid(&why)) return fail(why);
  if (method == Method::kAbc && !abc.IsValid(&why)) return fail(why);
  if (method == Method::kGa && !ga.IsValid(&why)) return fail(why);
  return true;
}

bool ReliabilityLimits::IsValid(std::string* error) const {
  if (!(min_overlap_share >= 0 && min_overlap_share <= 1)) { *error = "reliability: min_overlap_share must be in [0, 1]"; return false; }
  if (!(max_residual_ratio > 0)) { *error = "reliability: max_residual_ratio must be > 0"; return false; }
  if (!(max_ambiguity >= 0)) { *error = "reliability: max_ambiguity must be >= 0"; return false; }
  if (!(distinct_cells > 0)) { *error = "reliability: distinct_cells must be > 0"; return false; }
  if (!(min_condition >= 0 && min_condition <= 1)) { *error = "reliability: min_condition must be in [0, 1]"; return false; }
  if (!(max_slide_support > 0 && slide_cells > 0)) { *error = "reliability: max_slide_support and slide_cells must be > 0"; return false; }
  if (!(verdict_sigmas > 0)) { *error = "reliability: verdict_sigmas must be > 0"; return false; }
  if (!(prediction_error_deg >= 0 && prediction_error_distance >= 0 && prediction_slack_deg >= 0 &&
        prediction_slack_fraction >= 0)) {
    *error = "reliability: the prediction's error bounds must be >= 0 (0: not stated)";
    return false;
  }
  return true;
}

Eigen::Matrix3d UpRotation(UpAxis up) {
  Eigen::Matrix3d R = Eigen::Matrix3d::Identity();
  if (up == UpAxis::kZ) R << 1, 0, 0, 0, 0, 1, 0, -1, 0;   // z -> y, y -> -z
  if (up == UpAxis::kX) R << 0, -1, 0, 1, 0, 0, 0, 0, 1;   // x -> y, y -> -x
  return R;
}

Eigen::Matrix3d LevellingRotation(const std::vector<Eigen::Vector3f>& points, double max_tilt_deg) {
  if (points.size() < 3) return Eigen::Matrix3d::Identity();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  for (const auto& p : points) mean += p.cast<double>();
  mean /= points.size();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : points) {
    const Eigen::Vector3d d = p.cast<double>() - mean;
    cov += d * d.transpose();
  }
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  int best = 0;
  for (int k = 1; k < 3; ++k)
    if (std::abs(eig.eigenvectors()(1, k)) > std::abs(eig.eigenvectors()(1, best))) best = k;
  Eigen::Vector3d v = eig.eigenvectors().col(best);
  if (v.y() < 0) v = -v;
  const double tilt_deg = std::acos(std::clamp(v.y(), -1.0, 1.0)) * 180 / kPi;
  if (tilt_deg > max_tilt_deg) return Eigen::Matrix3d::Identity();
  return Eigen::Quaterniond::FromTwoVectors(v, Eigen::Vector3d::UnitY()).toRotationMatrix();
}

Result<SiftedPair> SiftOverlap(const pointcloud::PointCloud& model_cloud, const pointcloud::PointCloud& scene_cloud,
                               const PlanarMotion& predicted, const Register3dOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) return Error{why};
  SiftedPair out;
  std::vector<Eigen::Vector3f> model = Finite(model_cloud), scene = Finite(scene_cloud);
  out.model_points = model.size();
  out.scene_points = scene.size();
  if (model.size() < 10 || scene.size() < 10)
    return Error{"register3d: need at least 10 finite points in each cloud (model " + std::to_string(model.size()) +
                 ", scene " + std::to_string(scene.size()) + ")"};
  std::mt19937_64 rng(o.seed);

  // 1. The up axis onto y, rectification, and the predicted pose in the rectified frames.
  const Eigen::Matrix3d U = UpRotation(o.up);
  Eigen::Matrix4d Uh = Eigen::Matrix4d::Identity();
  Uh.topLeftCorner<3, 3>() = U;
  const Eigen::Matrix3d R = (o.rectify == RectifyMode::kShared ? LevellingRotation(Transformed(model, Uh), o.max_tilt_deg)
                                                               : Eigen::Matrix3d::Identity()) * U;
  out.rectification = R;
  Eigen::Matrix4d Rh = Eigen::Matrix4d::Identity();
  Rh.topLeftCorner<3, 3>() = R;
  if (!R.isIdentity()) {
    model = Transformed(model, Rh);
    scene = Transformed(scene, Rh);
  }
  // The motion's translations lie along the two axes other than up, in order.
  const Eigen::Vector3d t_input = o.up == UpAxis::kY   ? Eigen::Vector3d(predicted.tx, 0, predicted.tz)
                                  : o.up == UpAxis::kZ ? Eigen::Vector3d(predicted.tx, predicted.tz, 0)
                                                       : Eigen::Vector3d(0, predicted.tx, predicted.tz);
  const Eigen::Vector3d t_pred = R * t_input;
  const Eigen::Matrix4d P = PlanarPose(predicted.theta_rad, t_pred.x(), t_pred.z()).matrix();
  out.predicted = P;
  Eigen::Vector3f mlo, mhi;
  Bounds(model, &mlo, &mhi);
  out.extent = (mhi - mlo).norm();
  if (!(out.extent > 0)) return Error{"register3d: the model's points all coincide"};

  // 2. Overlap box and sifting.
  const double range_t = o.translation_range_fraction * out.extent;
  out.translation_range = range_t;
  // The scene as the search may place it: the predicted pose and the
  // rotations across the theta range (the translation range is the grow
  // below). A rotation error moves the scene's points by about theta x their
  // distance from the rotation axis, more than the translation range when
  // the scene lies far from it: cut from the prediction alone, the box missed
  // the overlap on starts 11-12 degrees off (table starts 14 and 17 of
  // register3d_bench, where the result stayed at the prediction).
  std::vector<std::vector<Eigen::Vector3f>> placed;
  const double theta_range = o.theta_range_deg * kPi / 180;
  for (double f : {0.0, -1.0, -0.5, 0.5, 1.0})
    placed.push_back(Transformed(scene, PlanarPose(predicted.theta_rad + f * theta_range, t_pred.x(), t_pred.z()).matrix()));
  Eigen::Vector3f slo, shi;
  Bounds(placed.front(), &slo, &shi);
  for (auto pts = placed.begin() + 1; pts != placed.end(); ++pts) {
    Eigen::Vector3f lo, hi;
    Bounds(*pts, &lo, &hi);
    slo = slo.cwiseMin(lo);
    shi = shi.cwiseMax(hi);
  }
  const Eigen::Vector3f grow = Eigen::Vector3f(range_t, 0, range_t);
  Eigen::Vector3f box_lo = mlo.cwiseMax(slo - grow), box_hi = mhi.cwiseMin(shi + grow);
  {
    std::vector<float> ys;
    ys.reserve(model.size());
    for (const auto& p : model) ys.push_back(p.y());
    box_lo.y() = std::max(box_lo.y(), Quantile(ys, o.y_trim_fraction));
    box_hi.y() = std::min(box_hi.y(), Quantile(ys, 1 - o.y_trim_fraction));
  }
  if ((box_lo.array() >= box_hi.array()).any())
    return Error{"register3d: the predicted motion leaves no overlap between the clouds' bounding boxes"};
  out.box_lower = box_lo;
  out.box_upper = box_hi;
  for (const auto& p : model)
    if (Inside(p, box_lo, box_hi)) out.model.push_back(p);
  // The scene is cut wider: its predicted position is off by up to the prediction's error.
  const Eigen::Vector3f scene_grow = 2 * grow + Eigen::Vector3f(0, range_t, 0) * 0.5f;
  for (size_t i = 0; i < scene.size(); ++i) {
    const bool in = std::any_of(placed.begin(), placed.end(), [&](const std::vector<Eigen::Vector3f>& pts) {
      return Inside(pts[i], box_lo - scene_grow, box_hi + scene_grow);
    });
    if (in) out.scene.push_back(scene[i]);
  }
  out.scene_in_box = out.scene.size();
  Subsample(&out.model, o.max_sifted_points, rng);
  Subsample(&out.scene, o.max_sifted_points, rng);
  if (out.model.size() < 10 || out.scene.size() < 10)
    return Error{"register3d: the predicted overlap holds too few points (model " + std::to_string(out.model.size()) +
                 ", scene " + std::to_string(out.scene.size()) + "); check the predicted motion"};
  return out;
}

Result<Register3dReport> Register3d(const pointcloud::PointCloud& model_cloud, const pointcloud::PointCloud& scene_cloud,
                                    const PlanarMotion& predicted, const Register3dOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  std::string why;
  auto sifted_or = SiftOverlap(model_cloud, scene_cloud, predicted, o);
  if (!sifted_or.ok()) return sifted_or.error();
  SiftedPair& sp = *sifted_or;
  Register3dReport rep;
  rep.model_points = sp.model_points;
  rep.scene_points = sp.scene_points;
  rep.extent = sp.extent;
  rep.rectification = sp.rectification;
  rep.sifted_model = sp.model.size();
  rep.sifted_scene = sp.scene.size();
  rep.seconds.sift = Seconds(t_start);  // rectification and sifting
  const Eigen::Matrix3d R = sp.rectification;
  Eigen::Matrix4d Rh = Eigen::Matrix4d::Identity();
  Rh.topLeftCorner<3, 3>() = R;
  const Eigen::Matrix4d P = sp.predicted;
  const Eigen::Vector3f box_lo = sp.box_lower, box_hi = sp.box_upper;
  const double range_t = sp.translation_range;
  std::vector<Eigen::Vector3f>& sifted_model = sp.model;  // moved into the ICP's index below
  const std::vector<Eigen::Vector3f>& sifted_scene = sp.scene;
  auto t0 = std::chrono::steady_clock::now();

  // 3. Quantisation on the GCP grid.
  t0 = std::chrono::steady_clock::now();
  rep.cell_size = o.cell_fraction * rep.extent;
  const std::vector<Eigen::Vector3f> quant_model = VoxelDownsample(sifted_model, rep.cell_size);
  const std::vector<Eigen::Vector3f> quant_scene = VoxelDownsample(sifted_scene, rep.cell_size);
  rep.quantised_model = quant_model.size();
  rep.quantised_scene = quant_scene.size();
  // Normals and roughness come from the sifted model (denser than the quantised one).
  ModelIndex index(std::move(sifted_model));
  std::vector<float> roughness;
  const std::vector<Eigen::Vector3f> quant_normals = EstimateNormals(index, quant_model, o.normal_neighbours, &roughness);
  roughness.erase(std::remove_if(roughness.begin(), roughness.end(), [](float r) { return !std::isfinite(r); }), roughness.end());
  rep.roughness = roughness.empty() ? 0 : Quantile(roughness, 0.5);
  rep.inlier_distance = std::max(o.inlier_sigmas * rep.roughness, o.inlier_cells * rep.cell_size);
  rep.verify_inlier_distance = std::max(o.verify_inlier_sigmas * std::sqrt(2.0) * rep.roughness, o.verify_floor_cells * rep.cell_size);
  GcpGrid grid;
  GcpOptions gcp;
  gcp.cell_size = rep.cell_size;
  gcp.max_distance = o.truncation_cells * rep.cell_size;
  if (o.method != Method::kIcp && !grid.Build(quant_model, gcp, &why, &quant_normals)) return Error{"register3d: " + why};
  rep.seconds.quantise = Seconds(t0);
  t0 = std::chrono::steady_clock::now();

  // 4-5. Search rounds. A round is the global search from its own seed, the
  // fine ICP from its distinct candidates (the verification), the weak-axis
  // restarts and the winner's ICP on all sifted scene points.
  IcpOptions io = FineIcpOptions(o, rep.cell_size);
  if (o.method == Method::kIcp) io.max_correspondence_distance = range_t;
  Eigen::Matrix4d Rinv = Eigen::Matrix4d::Identity();
  Rinv.topLeftCorner<3, 3>() = R.transpose();
  // Normals serve the point-to-plane ICP, the verification and the verdict.
  const std::vector<Eigen::Vector3f> model_normals = EstimateNormals(index, index.points(), o.normal_neighbours);
  const double reach = o.truncation_cells * rep.cell_size;
  const Scorer scorer{index, model_normals, sifted_scene, io, rep.verify_inlier_distance, rep.cell_size, reach};
  const double sigma = std::max(std::sqrt(2.0) * rep.roughness, o.verify_floor_cells * rep.cell_size);
  const Scorer judge{index, model_normals, sifted_scene, io, o.reliability.verdict_sigmas * sigma, rep.cell_size, reach};
  std::vector<Eigen::Vector3f> sub;  // an even subsample of the sifted scene
  const size_t stride = (sifted_scene.size() + o.verify_points - 1) / o.verify_points;
  for (size_t i = 0; i < sifted_scene.size(); i += stride) sub.push_back(sifted_scene[i]);

  // The search's cost options, bounds and seed do not change between rounds.
  CostOptions co;
  SearchBounds b;
  SourceVector seed;
  if (o.method != Method::kIcp) {
    co.inlier_distance = rep.inlier_distance;
    co.consensus = true;
    co.contradiction_weight = o.contradiction_weight;
    co.min_overlap = std::max<size_t>(1, static_cast<size_t>(o.min_overlap_fraction * quant_scene.size()));
    co.sensor_range = o.sensor_range > 0 ? o.sensor_range : rep.extent;
    const double range_box = o.box_range_fraction * rep.extent;
    const double range_theta = o.theta_range_deg * kPi / 180;
    for (int k = 0; k < 3; ++k) {
      seed[k] = box_hi[k];
      seed[3 + k] = box_lo[k];
      b.lower[k] = box_hi[k] - range_box;
      b.upper[k] = box_hi[k] + range_box;
      b.lower[3 + k] = box_lo[k] - range_box;
      b.upper[3 + k] = box_lo[k] + range_box;
    }
    seed[6] = predicted.theta_rad;
    seed[7] = P(0, 3);
    seed[8] = P(2, 3);
    b.lower[6] = seed[6] - range_theta;
    b.upper[6] = seed[6] + range_theta;
    for (int k = 7; k < 9; ++k) {
      b.lower[k] = seed[k] - range_t;
      b.upper[k] = seed[k] + range_t;
    }
    if (!b.IsValid(&why)) return Error{"register3d: " + why};
  }
  rep.seconds.icp += Seconds(t0);

  // The verdict weighs the result against every round's verified fits and
  // restart ends (rectified frames): a wrong basin that one search settled
  // in meets another round's better pose as its alternative.
  std::vector<Eigen::Matrix4d> alternatives;
  auto verdict_on = [&](const Eigen::Matrix4d& T, VerdictDetail* detail) {
    const VerdictInputs in{scorer, judge, sub, alternatives, P, sigma, rep.extent, sp.scene_in_box, sp.scene_points,
                           o.method == Method::kIcp, o.reliability};
    return Verdict(in, T, detail);
  };
  IcpResult icp;                      // the best round's final fit
  Eigen::Matrix4d start = P;          // the best round's search result (the verification's winner's start)
  double best_fine = 0, best_judged = 0;  // its FullConsensus scores at 1 and at verdict_sigmas sigmas
  Result<Reliability> verdict = Error{"register3d: no search round ran"};
  VerdictDetail detail;  // of the last verdict
  const int rounds = o.method == Method::kIcp ? 1 : o.search_rounds;
  const double radius = 0.5 * (box_hi - box_lo).cast<double>().norm();
  const RoundInputs round_inputs{o, grid, quant_scene, co, b, seed, P, radius, scorer, sub, Rinv, Rh};
  for (int round = 0; round < rounds; ++round) {
    const size_t first_candidate = rep.candidates.size();
    RoundResult r = SearchRound(round_inputs, round, &rep, &alternatives);
    t0 = std::chrono::steady_clock::now();
    // A later round's winner replaces the earlier one only when it scores
    // better at the verification's 1 sigma and at the verdict's
    // verdict_sigmas alike: at 1 sigma alone, a pose that barely meets the
    // model (few pairs for noise to contradict) can beat a right one.
    const double judged = judge.Score(r.icp.transform).score;
    if (round == 0 || (r.fine < best_fine && judged < best_judged)) {
      if (round > 0) alternatives.push_back(icp.transform);
      icp = r.icp;
      start = r.start;
      best_fine = r.fine;
      best_judged = judged;
      rep.winning_round = round;
      rep.verified_rank = static_cast<int>(first_candidate) + r.rank;
      rep.verified_score = r.verified;
      rep.restart_score = r.restart;
      rep.weak_won = r.restarts_won;
      rep.global_cost = r.found.best.cost;
      rep.global_overlap = r.found.best.overlap;
      rep.global_iterations = r.found.iterations;
    } else {
      alternatives.push_back(r.icp.transform);
    }
    rep.verified += r.verified_count;
    rep.search_rounds = round + 1;
    rep.seconds.icp += Seconds(t0);
    // min_search_rounds always run; further ones while the best is not reliable.
    if (round + 1 >= std::min(rounds, o.min_search_rounds) || round + 1 == rounds) {
      t0 = std::chrono::steady_clock::now();
      verdict = verdict_on(icp.transform, &detail);
      rep.seconds.icp += Seconds(t0);
      if (verdict.ok() && verdict->reliable) break;
    }
  }

  // Polish: where the verdict weighs an alternative above the result
  // (ambiguity over 1: no pose has net support at 1 sigma and the verdict
  // fell back to its own inlier distance), the fine ICP refits from that
  // alternative on all points, and the refit replaces the result if it keeps
  // the advantage.
  t0 = std::chrono::steady_clock::now();
  for (int k = 0; k < o.max_polish && verdict.ok() && verdict->ambiguity > 1 && detail.strongest >= 0; ++k) {
    const Scorer& weigher = detail.weighed_at_verdict_sigmas ? judge : scorer;
    IcpResult refit = Icp(index, sifted_scene, alternatives[static_cast<size_t>(detail.strongest)], io, &model_normals);
    if (!(weigher.Score(refit.transform).score < weigher.Score(icp.transform).score)) break;
    alternatives.push_back(icp.transform);
    icp = refit;
    ++rep.polished;
    verdict = verdict_on(icp.transform, &detail);
  }
  if (!verdict.ok()) return verdict.error();
  rep.reliability = std::move(*verdict);
  rep.seconds.icp += Seconds(t0);

  rep.icp_iterations = icp.iterations;
  rep.icp_converged = icp.converged;
  rep.rms = icp.rms;
  rep.overlap = icp.pairs;
  rep.icp_overlap = icp.overlap;

  // Back to the input frames: T = R^-1 T' R.
  rep.transform = Rinv * icp.transform * Rh;
  rep.global_transform = Rinv * start * Rh;
  rep.seconds.total = Seconds(t_start);
  return rep;
}

pointcloud::PointCloud Merge(const pointcloud::PointCloud& model, const pointcloud::PointCloud& scene,
                             const Eigen::Matrix4d& transform) {
  pointcloud::PointCloud out = pointcloud::RemoveNonFinite(model);
  const auto moved = Transformed(pointcloud::RemoveNonFinite(scene).points, transform);
  out.points.insert(out.points.end(), moved.begin(), moved.end());
  return out;
}

void TransformError(const Eigen::Matrix4d& estimate, const Eigen::Matrix4d& truth, double* rotation_deg, double* translation) {
  const Eigen::Matrix3d dR = estimate.topLeftCorner<3, 3>().transpose() * truth.topLeftCorner<3, 3>();
  *rotation_deg = std::acos(std::clamp((dR.trace() - 1) / 2, -1.0, 1.0)) * 180 / kPi;
  *translation = (estimate.topRightCorner<3, 1>() - truth.topRightCorner<3, 1>()).norm();
}

}  // namespace combwatch::register3d
