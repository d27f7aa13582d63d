#include "bench/register3d/views.h"

#include <algorithm>
#include <cmath>

#include "core/register3d/search.h"

namespace combwatch::bench3d {

constexpr double kPi = 3.14159265358979323846;

Result<ViewPair> MakeViewPair(const pointcloud::PointCloud& full_cloud, const ViewPairOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::vector<Eigen::Vector3f> pts = pointcloud::RemoveNonFinite(full_cloud).points;
  if (pts.size() < 100) return Error{"view pair: fewer than 100 finite points"};
  if (o.max_points && pts.size() > o.max_points) {
    std::shuffle(pts.begin(), pts.end(), rng);
    pts.resize(o.max_points);
  }
  Eigen::Vector3f lo = pts[0], hi = pts[0];
  for (const auto& p : pts) { lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
  ViewPair pair;
  pair.extent = (hi - lo).norm();
  // The cut positions are quantiles of x over the surface, not over the points:
  // one sample per occupied voxel, so a densely scanned patch (bun0.pcd holds
  // 20% of its points in a 0.15-unit bunny inside a 30-unit scene) does not
  // turn "20% overlap" into a sliver a cell thick.
  std::vector<float> xs;
  if (o.overlap_measure == OverlapMeasure::kSurface) {
    for (const auto& p : register3d::VoxelDownsample(pts, pair.extent * o.surface_cell_fraction)) xs.push_back(p.x());
  } else {
    for (const auto& p : pts) xs.push_back(p.x());
  }
  std::sort(xs.begin(), xs.end());
  const float cut_a = xs[static_cast<size_t>((0.5 + o.overlap_fraction / 2) * (xs.size() - 1))];
  const float cut_b = xs[static_cast<size_t>((0.5 - o.overlap_fraction / 2) * (xs.size() - 1))];

  std::uniform_real_distribution<double> u01(0, 1);
  const double sign = u01(rng) < 0.5 ? -1 : 1;
  const double theta = sign * (o.min_rotation_deg + u01(rng) * (o.max_rotation_deg - o.min_rotation_deg)) * kPi / 180;
  const double dir = u01(rng) * 2 * kPi;
  const double tx = o.translation_fraction * pair.extent * std::cos(dir), tz = o.translation_fraction * pair.extent * std::sin(dir);
  pair.truth_motion = {theta, tx, tz};
  pair.truth = register3d::PlanarPose(theta, tx, tz).matrix();
  const Eigen::Matrix4f inv = pair.truth.inverse().cast<float>();
  std::normal_distribution<float> noise(0, static_cast<float>(o.noise_fraction * pair.extent));
  auto noisy = [&](const Eigen::Vector3f& p) -> Eigen::Vector3f { return p + Eigen::Vector3f(noise(rng), noise(rng), noise(rng)); };
  for (const auto& p : pts) {
    if (p.x() <= cut_a) pair.model.points.push_back(noisy(p));
    if (p.x() >= cut_b) pair.scene.points.push_back(noisy(inv.topLeftCorner<3, 3>() * p + inv.topRightCorner<3, 1>()));
  }
  return pair;
}

register3d::PlanarMotion PerturbedMotion(const ViewPair& pair, const StartOptions& o, std::mt19937_64& rng) {
  std::uniform_real_distribution<double> u(-1, 1);
  register3d::PlanarMotion m = pair.truth_motion;
  m.theta_rad += u(rng) * o.theta_error_deg * kPi / 180;
  m.tx += u(rng) * o.translation_error_fraction * pair.extent;
  m.tz += u(rng) * o.translation_error_fraction * pair.extent;
  return m;
}

bool Succeeded(const Eigen::Matrix4d& estimate, const ViewPair& pair, double* rotation_deg, double* translation) {
  double r, t;
  register3d::TransformError(estimate, pair.truth, &r, &t);
  if (rotation_deg) *rotation_deg = r;
  if (translation) *translation = t;
  return r < 2.0 && t < 0.02 * pair.extent;
}

}  // namespace combwatch::bench3d
