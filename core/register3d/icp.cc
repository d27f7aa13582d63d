#include "core/register3d/icp.h"

#include <cmath>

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

bool ModelIndex::Nearest(const Eigen::Vector3f& p, size_t* index, float* distance_sq) const {
  if (impl_->points.empty()) return false;
  uint32_t idx = 0;
  float d2 = 0;
  if (impl_->tree.knnSearch(p.data(), 1, &idx, &d2) < 1) return false;
  *index = idx;
  *distance_sq = d2;
  return true;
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
    if (model.Nearest(R * p + t, &idx, &d2) && d2 <= max_d2) { sum += d2; ++n; }
  }
  *pairs = n;
  *rms = n ? std::sqrt(sum / n) : 0;
}

IcpResult Icp(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& initial,
              const IcpOptions& o) {
  IcpResult r;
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
    Eigen::Vector3d cs = Eigen::Vector3d::Zero(), cm = Eigen::Vector3d::Zero();
    std::vector<std::pair<Eigen::Vector3d, Eigen::Vector3d>> pairs;
    pairs.reserve(scene.size());
    for (const auto& p : scene) {
      const Eigen::Vector3d q = R * p.cast<double>() + t;
      size_t idx;
      float d2;
      if (!model.Nearest(q.cast<float>(), &idx, &d2) || d2 > max_d2) continue;
      pairs.emplace_back(q, mp[idx].cast<double>());
      cs += q;
      cm += pairs.back().second;
    }
    if (pairs.size() < o.min_pairs) break;
    cs /= pairs.size();
    cm /= pairs.size();
    Eigen::Matrix3d H = Eigen::Matrix3d::Zero();
    for (const auto& [q, m] : pairs) H += (q - cs) * (m - cm).transpose();
    Eigen::JacobiSVD<Eigen::Matrix3d> svd(H, Eigen::ComputeFullU | Eigen::ComputeFullV);
    Eigen::Matrix3d D = Eigen::Matrix3d::Identity();
    if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) D(2, 2) = -1;
    const Eigen::Matrix3d dR = svd.matrixV() * D * svd.matrixU().transpose();
    const Eigen::Vector3d dt = cm - dR * cs;
    Eigen::Matrix4d step = Eigen::Matrix4d::Identity();
    step.topLeftCorner<3, 3>() = dR;
    step.topRightCorner<3, 1>() = dt;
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

}  // namespace combwatch::register3d
