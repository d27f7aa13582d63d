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
  bool Build(const std::vector<Eigen::Vector3f>& model, const GcpOptions& options, std::string* error);

  double Closest(const Eigen::Vector3f& p) const {
    const Eigen::Vector3f g = (p - origin_) * inv_cell_;
    if (!(g.x() >= 0 && g.y() >= 0 && g.z() >= 0)) return max_distance_;  // also NaN
    const int64_t ix = static_cast<int64_t>(g.x()), iy = static_cast<int64_t>(g.y()), iz = static_cast<int64_t>(g.z());
    if (ix >= dims_[0] || iy >= dims_[1] || iz >= dims_[2]) return max_distance_;
    const int32_t idx = nearest_[(iz * dims_[1] + iy) * dims_[0] + ix];
    if (idx < 0) return max_distance_;
    const double d = (model_[idx] - p).norm();
    return d < max_distance_ ? d : max_distance_;
  }
  double max_distance() const { return max_distance_; }
  double cell_size() const { return 1.0 / inv_cell_; }
  size_t cells() const { return nearest_.size(); }

 private:
  std::vector<Eigen::Vector3f> model_;
  std::vector<int32_t> nearest_;
  Eigen::Vector3f origin_ = Eigen::Vector3f::Zero();
  float inv_cell_ = 1;
  int64_t dims_[3] = {0, 0, 0};
  double max_distance_ = 0;
};

}  // namespace combwatch::register3d
