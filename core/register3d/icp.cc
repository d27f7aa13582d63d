#include "core/register3d/icp.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include <Eigen/Eigenvalues>
#include <Eigen/SVD>
#include <nanoflann.hpp>

namespace combwatch::register3d {

bool IcpOptions::IsValid(std::string* error) const {
  if (max_iterations < 1) { *error = "icp max_iterations must be >= 1"; return false; }
  if (!(max_correspondence_distance > 0)) { *error = "icp max_correspondence_distance must be > 0"; return false; }
  if (min_correspondence_distance < 0 || min_correspondence_distance > max_correspondence_distance) {
    *error = "icp min_correspondence_distance must be in [0, max_correspondence_distance]";
    return false;
  }
  if (!(distance_shrink > 0 && distance_shrink <= 1)) { *error = "icp distance_shrink must be in (0, 1]"; return false; }
  if (convergence_translation < 0 || convergence_rotation_rad < 0) { *error = "icp convergence thresholds must be >= 0"; return false; }
  if (min_pairs < 3) { *error = "icp min_pairs must be >= 3"; return false; }
  return true;
}

namespace {
struct CloudAdaptor {
  const std::vector<Eigen::Vector3f>& pts;
  size_t kdtree_get_point_count() const { return pts.size(); }
  float kdtree_get_pt(size_t i, size_t dim) const { return pts[i][dim]; }
  template <class Box>
  bool kdtree_get_bbox(Box&) const { return false; }
};
using Tree = nanoflann::KDTreeSingleIndexAdaptor<nanoflann::L2_Simple_Adaptor<float, CloudAdaptor>, CloudAdaptor, 3, uint32_t>;
}  // namespace

struct ModelIndex::Impl {
  std::vector<Eigen::Vector3f> points;
  CloudAdaptor adaptor;
  Tree tree;
  explicit Impl(std::vector<Eigen::Vector3f> p) : points(std::move(p)), adaptor{points}, tree(3, adaptor, nanoflann::KDTreeSingleIndexAdaptorParams(16)) {
    tree.buildIndex();
  }
};

ModelIndex::ModelIndex(std::vector<Eigen::Vector3f> model) {
  std::vector<Eigen::Vector3f> finite;
  finite.reserve(model.size());
  for (const auto& p : model)
    if (p.allFinite()) finite.push_back(p);
  impl_ = std::make_unique<Impl>(std::move(finite));
}
ModelIndex::~ModelIndex() = default;

const std::vector<Eigen::Vector3f>& ModelIndex::points() const { return impl_->points; }

namespace {
// nanoflann's result set for the one nearest point within a bound: its worst
// distance starts at the bound, so the search prunes every branch beyond it
// instead of walking to the nearest point however far it is. Within the
// bound it keeps what KNNResultSet(1) keeps: the first point found at the
// least distance (a tie does not replace it).
struct NearestWithinSet {
  float worst;  // the bound, then the best distance found
  uint32_t index = 0;
  bool found = false;
  bool full() const { return true; }
  bool addPoint(float d2, uint32_t i) {
    if (d2 < worst) {
      worst = d2;
      index = i;
      found = true;
    }
    return true;
  }
  float worstDist() const { return worst; }
};
}  // namespace

bool ModelIndex::Nearest(const Eigen::Vector3f& p, size_t* index, float* distance_sq, float max_distance_sq) const {
  if (impl_->points.empty() || !(max_distance_sq >= 0)) return false;
  // The leaves take a point only when strictly nearer than the worst
  // distance: start just above the bound so that the bound is inclusive.
  NearestWithinSet result{std::nextafter(max_distance_sq, std::numeric_limits<float>::infinity())};
  impl_->tree.findNeighbors(result, p.data(), nanoflann::SearchParams());
  if (!result.found) return false;
  *index = result.index;
  *distance_sq = result.worst;
  return true;
}

std::vector<uint32_t> ModelIndex::Neighbours(const Eigen::Vector3f& p, size_t k) const {
  std::vector<uint32_t> idx(std::min(k, impl_->points.size()));
  std::vector<float> d2(idx.size());
  if (idx.empty()) return idx;
  idx.resize(impl_->tree.knnSearch(p.data(), idx.size(), idx.data(), d2.data()));
  return idx;
}

std::vector<Eigen::Vector3f> EstimateNormals(const ModelIndex& model, const std::vector<Eigen::Vector3f>& at, size_t k,
                                             std::vector<float>* roughness) {
  std::vector<Eigen::Vector3f> normals(at.size(), Eigen::Vector3f::Zero());
  if (roughness) roughness->assign(at.size(), std::numeric_limits<float>::quiet_NaN());
  const auto& mp = model.points();
  for (size_t i = 0; i < at.size(); ++i) {
    const std::vector<uint32_t> nb = model.Neighbours(at[i], k);
    if (nb.size() < 3) continue;
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (uint32_t j : nb) mean += mp[j].cast<double>();
    mean /= nb.size();
    Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
    for (uint32_t j : nb) {
      const Eigen::Vector3d d = mp[j].cast<double>() - mean;
      cov += d * d.transpose();
    }
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
    normals[i] = eig.eigenvectors().col(0).cast<float>();
    if (roughness) (*roughness)[i] = static_cast<float>(std::sqrt(std::max(0.0, eig.eigenvalues()(0)) / nb.size()));
  }
  return normals;
}

void ClosestPointStats(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T,
                       double max_distance, size_t* pairs, double* rms) {
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  const float max_d2 = static_cast<float>(max_distance * max_distance);
  double sum = 0;
  size_t n = 0;
  for (const auto& p : scene) {
    size_t idx;
    float d2;
    if (model.Nearest(R * p + t, &idx, &d2, max_d2)) { sum += d2; ++n; }
  }
  *pairs = n;
  *rms = n ? std::sqrt(sum / n) : 0;
}

namespace {

// The xi of trimmed ICP over distances sorted ascending, of n scene points in all.
size_t TrimmedCount(const std::vector<double>& sorted_d2, size_t n, double min_overlap, double lambda) {
  const size_t first = std::max<size_t>(3, static_cast<size_t>(std::ceil(min_overlap * n)));
  if (sorted_d2.size() <= first) return sorted_d2.size();
  double sum = 0, best_psi = std::numeric_limits<double>::infinity();
  size_t best = sorted_d2.size();
  for (size_t k = 0; k < sorted_d2.size(); ++k) {
    sum += sorted_d2[k];
    const size_t count = k + 1;
    if (count < first) continue;
    const double xi = static_cast<double>(count) / n;
    const double psi = (sum / count) / std::pow(xi, 1 + lambda);
    if (psi <= best_psi) { best_psi = psi; best = count; }  // ties (exact duplicates, psi 0): the larger overlap
  }
  return best;
}

// One Gauss-Newton step of point-to-plane (planar or full 6-dof, small angles), as a left update.
Eigen::Matrix4d PlaneStep(const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& pairs,
                          const std::vector<Eigen::Vector3d>& normals, bool planar) {
  Eigen::Matrix<double, 6, 6> A = Eigen::Matrix<double, 6, 6>::Zero();
  Eigen::Matrix<double, 6, 1> b = Eigen::Matrix<double, 6, 1>::Zero();
  for (size_t i = 0; i < pairs.size(); ++i) {
    const auto& [q, m] = pairs[i];
    const Eigen::Vector3d& n = normals[i];
    Eigen::Matrix<double, 6, 1> J;
    J << q.cross(n), n;  // d(n.(R q + t - m)) / d(omega, t) at identity
    const double res = n.dot(q - m);
    A += J * J.transpose();
    b -= J * res;
  }
  Eigen::Matrix<double, 6, 1> x = Eigen::Matrix<double, 6, 1>::Zero();
  if (planar) {
    const int idx[3] = {1, 3, 5};  // omega_y, t_x, t_z
    Eigen::Matrix3d Ap;
    Eigen::Vector3d bp;
    for (int r = 0; r < 3; ++r) {
      bp(r) = b(idx[r]);
      for (int c = 0; c < 3; ++c) Ap(r, c) = A(idx[r], idx[c]);
    }
    const Eigen::Vector3d xp = Ap.ldlt().solve(bp);
    for (int r = 0; r < 3; ++r) x(idx[r]) = xp(r);
  } else {
    x = A.ldlt().solve(b);
  }
  Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
  const Eigen::Vector3d omega = x.head<3>();
  if (omega.norm() > 0) step.topLeftCorner<3, 3>() = Eigen::AngleAxisd(omega.norm(), omega.normalized()).toRotationMatrix();
  step.topRightCorner<3, 1>() = x.tail<3>();
  return step;
}

// Closed-form point-to-point step (Kabsch); planar: the rotation about y only.
Eigen::Matrix4d PointStep(const std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>>& pairs, bool planar) {
  Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cm = Eigen::Vector3d::Zero();
  for (const auto& [q, m] : pairs) { cs += q; cm += m; }
  cs /= pairs.size();
  cm /= pairs.size();
  Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
  for (const auto& [q, m] : pairs) H += (q - cs) * (m - cm).transpose();
  Eigen::Matrix3d dR;
  if (planar) {
    // Maximise sum (m - cm) . R_y(a) (q - cs): tan a = (H_zx - H_xz) / (H_xx + H_zz).
    const double a = std::atan2(H(2, 0) - H(0, 2), H(0, 0) + H(2, 2));
    dR = Eigen::AngleAxisd(a, Eigen::Vector3d::UnitY()).toRotationMatrix();
  } else {
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
    dR = svd.matrixV() * D * svd.matrixU().transpose();
  }
  Eigen::Vector3d dt = cm - dR * cs;
  if (planar) dt.y() = 0;
  Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
  step.topLeftCorner<3, 3>() = dR;
  step.topRightCorner<3, 1>() = dt;
  return step;
}

}  // namespace

double TrimmedObjective(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T,
                        double max_distance, double min_overlap, double lambda, double* xi) {
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  std::vector<double> d2s;
  d2s.reserve(scene.size());
  for (const auto& p : scene) {
    size_t idx;
    float d2;
    if (model.Nearest(R * p + t, &idx, &d2, static_cast<float>(max_distance * max_distance))) d2s.push_back(d2);
  }
  std::sort(d2s.begin(), d2s.end());
  const size_t keep = TrimmedCount(d2s, scene.size(), min_overlap, lambda);
  if (keep == 0) { if (xi) *xi = 0; return std::numeric_limits<double>::infinity(); }
  double sum = 0;
  for (size_t k = 0; k < keep; ++k) sum += d2s[k];
  const double share = static_cast<double>(keep) / scene.size();
  if (xi) *xi = share;
  return (sum / keep) / std::pow(share, 1 + lambda);
}

IcpResult Icp(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& initial,
              const IcpOptions& o, const std::vector<Eigen::Vector3f>* given_normals) {
  IcpResult r;
  std::vector<Eigen::Vector3f> estimated;
  if (o.point_to_plane && !(given_normals && given_normals->size() == model.points().size()))
    estimated = EstimateNormals(model, model.points());
  const std::vector<Eigen::Vector3f>& model_normals = estimated.empty() && given_normals ? *given_normals : estimated;
  r.transform = initial;
  const double min_d = o.min_correspondence_distance > 0 ? o.min_correspondence_distance : o.max_correspondence_distance;
  const double eps_t = o.convergence_translation > 0 ? o.convergence_translation : 1e-4 * min_d;
  double dist = o.max_correspondence_distance;
  const auto& mp = model.points();
  for (int it = 0; it < o.max_iterations; ++it) {
    r.iterations = it + 1;
    const Eigen::Matrix3d R = r.transform.topLeftCorner<3, 3>();
    const Eigen::Vector3d t = r.transform.topRightCorner<3, 1>();
    const double max_d2 = dist * dist;
    struct Pair { double d2; Eigen::Vector3d q; uint32_t m; };
    std::vector<Pair> found;
    found.reserve(scene.size());
    for (const auto& p : scene) {
      const Eigen::Vector3d q = R * p.cast<double>() + t;
      size_t idx;
      float d2;
      if (!model.Nearest(q.cast<float>(), &idx, &d2, static_cast<float>(max_d2))) continue;
      found.push_back({d2, q, static_cast<uint32_t>(idx)});
    }
    size_t keep = found.size();
    if (o.trimmed) {
      std::sort(found.begin(), found.end(), [](const Pair& a, const Pair& b) { return a.d2 < b.d2; });
      std::vector<double> d2s;
      d2s.reserve(found.size());
      for (const auto& f : found) d2s.push_back(f.d2);
      keep = TrimmedCount(d2s, scene.size(), o.min_overlap, o.trim_lambda);
      r.overlap = static_cast<double>(keep) / scene.size();
    }
    if (keep < o.min_pairs) break;
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> pairs;
    std::vector<Eigen::Vector3d> normals;
    pairs.reserve(keep);
    for (size_t k = 0; k < keep; ++k) {
      pairs.emplace_back(found[k].q, mp[found[k].m].cast<double>());
      if (o.point_to_plane) normals.push_back(model_normals[found[k].m].cast<double>());
    }
    const Eigen::Matrix4d step = o.point_to_plane ? PlaneStep(pairs, normals, o.planar) : PointStep(pairs, o.planar);
    const Eigen::Matrix3d dR = step.topLeftCorner<3, 3>();
    const Eigen::Vector3d dt = step.topRightCorner<3, 1>();
    r.transform = step * r.transform;
    const double angle = Eigen::AngleAxisd(dR).angle();
    const bool at_final_distance = dist <= min_d * (1 + 1e-9);
    if (at_final_distance && dt.norm() < eps_t && angle < o.convergence_rotation_rad) {
      r.converged = true;
      break;
    }
    dist = std::max(min_d, dist * o.distance_shrink);
  }
  ClosestPointStats(model, scene, r.transform, min_d, &r.pairs, &r.rms);
  return r;
}

ConsensusCount FullConsensus(const ModelIndex& model, const std::vector<Eigen::Vector3f>& model_normals,
                             const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T, double inlier_distance,
                             double tangential_limit, double reach) {
  ConsensusCount c;
  const Eigen::Matrix3f R = T.topLeftCorner<3, 3>().cast<float>();
  const Eigen::Vector3f t = T.topRightCorner<3, 1>().cast<float>();
  const float reach2 = static_cast<float>(reach * reach), inlier = static_cast<float>(inlier_distance),
              tangential_limit_f = static_cast<float>(tangential_limit);
  const auto& mp = model.points();
  for (const auto& p : scene) {
    const Eigen::Vector3f q = R * p + t;
    size_t idx;
    float d2;
    if (!model.Nearest(q, &idx, &d2, reach2) || !(d2 < reach2)) continue;
    const Eigen::Vector3f d = q - mp[idx];
    const Eigen::Vector3f& n = model_normals[idx];
    float along = std::sqrt(d2), tangential = 0;
    if (n.squaredNorm() > 0) {
      const float a = n.dot(d);
      along = std::abs(a);
      tangential = (d - a * n).norm();
    }
    if (along >= inlier) { ++c.contradicted; continue; }
    if (tangential < tangential_limit_f) ++c.supported;
  }
  c.score = scene.empty() ? 0 : (static_cast<double>(c.contradicted) - static_cast<double>(c.supported)) / scene.size();
  return c;
}

}  // namespace combwatch::register3d
