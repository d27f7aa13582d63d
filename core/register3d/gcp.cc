#include "core/register3d/gcp.h"

#include <cmath>
#include <limits>
#include <unordered_map>

namespace combwatch::register3d {

std::vector<Eigen::Vector3f> VoxelDownsample(const std::vector<Eigen::Vector3f>& points, double cell_size) {
  struct Sum {
    Eigen::Vector3d sum = Eigen::Vector3d::Zero();
    int n = 0;
  };
  std::unordered_map<uint64_t, size_t> cell_of;
  std::vector<Sum> sums;
  cell_of.reserve(points.size() / 4 + 16);
  const double inv = 1.0 / cell_size;
  for (const auto& p : points) {
    if (!p.allFinite()) continue;
    // 21 bits a coordinate around an offset: ample for any grid the callers build.
    auto q = [&](float v) { return static_cast<uint64_t>(static_cast<int64_t>(std::floor(v * inv)) + (1 << 20)) & 0x1fffff; };
    const uint64_t key = (q(p.x()) << 42) | (q(p.y()) << 21) | q(p.z());
    auto [it, inserted] = cell_of.try_emplace(key, sums.size());
    if (inserted) sums.emplace_back();
    sums[it->second].sum += p.cast<double>();
    sums[it->second].n += 1;
  }
  std::vector<Eigen::Vector3f> out;
  out.reserve(sums.size());
  for (const auto& s : sums) out.push_back((s.sum / s.n).cast<float>());
  return out;
}

bool GcpOptions::IsValid(std::string* error) const {
  if (!(cell_size > 0) || !std::isfinite(cell_size)) { *error = "gcp cell_size must be > 0"; return false; }
  if (!(max_distance >= cell_size) || !std::isfinite(max_distance)) { *error = "gcp max_distance must be >= cell_size"; return false; }
  if (max_cells == 0) { *error = "gcp max_cells must be > 0"; return false; }
  return true;
}

bool GcpGrid::Build(const std::vector<Eigen::Vector3f>& model, const GcpOptions& o, std::string* error,
                    const std::vector<Eigen::Vector3f>* normals) {
  if (!o.IsValid(error)) return false;
  if (normals && normals->size() != model.size()) { *error = "gcp: normals and model differ in size"; return false; }
  model_.clear();
  normals_.clear();
  for (size_t i = 0; i < model.size(); ++i) {
    if (!model[i].allFinite()) continue;
    model_.push_back(model[i]);
    if (normals) normals_.push_back((*normals)[i].allFinite() ? (*normals)[i] : Eigen::Vector3f::Zero());
  }
  cell_size_f_ = static_cast<float>(o.cell_size);
  if (model_.empty()) { *error = "gcp: empty model"; return false; }
  Eigen::Vector3f lo = model_[0], hi = model_[0];
  for (const auto& p : model_) { lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
  const float grow = static_cast<float>(o.max_distance);
  origin_ = lo - Eigen::Vector3f::Constant(grow);
  inv_cell_ = static_cast<float>(1.0 / o.cell_size);
  double cells = 1;
  for (int k = 0; k < 3; ++k) {
    dims_[k] = static_cast<int64_t>(std::ceil((hi[k] - lo[k] + 2 * grow) * inv_cell_)) + 1;
    cells *= static_cast<double>(dims_[k]);
  }
  if (cells > static_cast<double>(o.max_cells)) {
    *error = "gcp: grid of " + std::to_string(static_cast<int64_t>(cells)) + " cells exceeds max_cells " + std::to_string(o.max_cells) + " (raise the cell size)";
    return false;
  }
  max_distance_ = o.max_distance;
  nearest_.assign(static_cast<size_t>(cells), -1);
  std::vector<float> best(nearest_.size(), std::numeric_limits<float>::infinity());
  const int reach = static_cast<int>(std::ceil(o.max_distance * inv_cell_));
  const float cell = static_cast<float>(o.cell_size);
  for (size_t i = 0; i < model_.size(); ++i) {
    const Eigen::Vector3f g = (model_[i] - origin_) * inv_cell_;
    const int cx = static_cast<int>(g.x()), cy = static_cast<int>(g.y()), cz = static_cast<int>(g.z());
    for (int z = std::max(0, cz - reach); z <= std::min<int>(dims_[2] - 1, cz + reach); ++z)
      for (int y = std::max(0, cy - reach); y <= std::min<int>(dims_[1] - 1, cy + reach); ++y)
        for (int x = std::max(0, cx - reach); x <= std::min<int>(dims_[0] - 1, cx + reach); ++x) {
          const Eigen::Vector3f centre = origin_ + Eigen::Vector3f(x + 0.5f, y + 0.5f, z + 0.5f) * cell;
          const float d2 = (centre - model_[i]).squaredNorm();
          const size_t c = (static_cast<size_t>(z) * dims_[1] + y) * dims_[0] + x;
          if (d2 < best[c]) { best[c] = d2; nearest_[c] = static_cast<int32_t>(i); }
        }
  }
  return true;
}

}  // namespace combwatch::register3d
