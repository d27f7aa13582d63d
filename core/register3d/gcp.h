// Uniform space quantisation and grid closest point (GCP).
//
// VoxelDownsample keeps one point per occupied cubic cell of side `cell_size`
// (the centroid of the cell's points). GcpGrid precomputes, for every cell of
// a dense grid over the model's bounding box (grown by `max_distance`), the
// model point nearest the cell's centre among those within `max_distance`, so
// a closest-point query costs one array look-up: Closest(p) is the distance
// from p to that stored point, truncated at max_distance (also for p outside
// the grid or where no model point is near). The answer is exact to within a
// cell's half-diagonal, which is the point of the method: the global search
// needs a cheap, bounded cost, the ICP that follows needs the exact one.
#pragma once

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <string>
#include <vector>

#include <Eigen/Core>

namespace combwatch::register3d {

std::vector<Eigen::Vector3f> VoxelDownsample(const std::vector<Eigen::Vector3f>& points, double cell_size);

struct GcpOptions {
  double cell_size = 0;          // side of a cell in the clouds' units; > 0
  double max_distance = 0;       // truncation of the closest-point distance; >= cell_size
  size_t max_cells = 4'000'000;  // refuse grids larger than this (memory: 4 bytes a cell)
  bool IsValid(std::string* error) const;
};

class GcpGrid {
 public:
  // Fails (returns false, error set) when the options are invalid, the model is
  // empty or the grid would exceed max_cells.
  // With `normals` (one unit normal per model point, as EstimateNormals gives),
  // PlaneDistance measures along the normal.
  bool Build(const std::vector<Eigen::Vector3f>& model, const GcpOptions& options, std::string* error,
             const std::vector<Eigen::Vector3f>* normals = nullptr);

  double Closest(const Eigen::Vector3f& p) const {
    const int32_t idx = Lookup(p);
    if (idx < 0) return max_distance_;
    const double d = (model_[idx] - p).norm();
    return d < max_distance_ ? d : max_distance_;
  }
  // Point-to-plane residual: with d = p - m (m the cell's stored point, n its
  // normal), sqrt((n.d)^2 + max(0, |d - n (n.d)| - cell)^2), truncated at
  // max_distance. Sliding within a cell along the surface is the grid's
  // quantisation, not misfit, so the tangential part is forgiven up to one
  // cell; along the normal the residual is as exact as the normal, which lets
  // the cost resolve the pose far below the cell size. Without normals (or a
  // zero normal) it is Closest(p).
  double PlaneDistance(const Eigen::Vector3f& p) const {
    const int32_t idx = Lookup(p);
    if (idx < 0) return max_distance_;
    const Eigen::Vector3f d = p - model_[idx];
    const float dist = d.norm();
    if (!(dist < max_distance_)) return max_distance_;
    if (normals_.empty()) return dist;
    const Eigen::Vector3f& n = normals_[idx];
    const float along = n.dot(d);
    if (n.squaredNorm() == 0) return dist;
    const float tangential = std::max(0.f, (d - along * n).norm() - cell_size_f_);
    const double r = std::sqrt(along * along + tangential * tangential);
    return r < max_distance_ ? r : max_distance_;
  }
  // p against its cell's stored point m and normal n (d = p - m): |n.d| in
  // *along and |d - n (n.d)| in *tangential; false when no model point is
  // within max_distance (nothing to compare with). Without normals *along is
  // |d| and *tangential 0.
  bool Residual(const Eigen::Vector3f& p, float* along, float* tangential) const {
    const int32_t idx = Lookup(p);
    if (idx < 0) return false;
    const Eigen::Vector3f d = p - model_[idx];
    const float dist = d.norm();
    if (!(dist < max_distance_)) return false;
    if (normals_.empty() || normals_[idx].squaredNorm() == 0) {
      *along = dist;
      *tangential = 0;
      return true;
    }
    const float a = normals_[idx].dot(d);
    *along = std::abs(a);
    *tangential = (d - a * normals_[idx]).norm();
    return true;
  }
  bool has_normals() const { return !normals_.empty(); }
  double max_distance() const { return max_distance_; }
  double cell_size() const { return 1.0 / inv_cell_; }
  size_t cells() const { return nearest_.size(); }

 private:
  // The stored model point of p's cell; -1 outside the grid or where none is near.
  int32_t Lookup(const Eigen::Vector3f& p) const {
    const Eigen::Vector3f g = (p - origin_) * inv_cell_;
    if (!(g.x() >= 0 && g.y() >= 0 && g.z() >= 0)) return -1;  // also NaN
    const int64_t ix = static_cast<int64_t>(g.x()), iy = static_cast<int64_t>(g.y()), iz = static_cast<int64_t>(g.z());
    if (ix >= dims_[0] || iy >= dims_[1] || iz >= dims_[2]) return -1;
    return nearest_[(iz * dims_[1] + iy) * dims_[0] + ix];
  }

  std::vector<Eigen::Vector3f> model_, normals_;
  float cell_size_f_ = 1;
  std::vector<int32_t> nearest_;
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  float inv_cell_ = 1;
  int64_t dims_[3] = {0, 0, 0};
  double max_distance_ = 0;
};

}  // namespace combwatch::register3d
