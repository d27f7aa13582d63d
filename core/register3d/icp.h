// Point-to-point ICP with a nanoflann k-d tree over the model.
//
// Icp finds the rigid transform T (4x4, scene -> model) that minimises the
// mean squared distance from T * scene points to their closest model points,
// starting from `initial`. Each iteration pairs every scene point with its
// closest model point, drops pairs farther than the current correspondence
// distance, and solves the pairs in closed form (Kabsch/Umeyama, no scale).
// The correspondence distance starts at max_correspondence_distance and
// shrinks by `distance_shrink` per iteration down to min_correspondence_distance;
// the loop ends when an update moves less than the convergence thresholds at
// the final distance, or after max_iterations.
#pragma once

#include <memory>
#include <string>
#include <vector>

#include <Eigen/Core>
#include <Eigen/Geometry>

namespace combwatch::register3d {

struct IcpOptions {
  int max_iterations = 50;
  double max_correspondence_distance = 0;  // > 0, clouds' units
  double min_correspondence_distance = 0;  // in (0, max]; 0 = same as max
  double distance_shrink = 0.85;           // in (0, 1]
  double convergence_translation = 0;      // 0 = 1e-4 * min distance
  double convergence_rotation_rad = 1e-5;
  size_t min_pairs = 6;                    // fewer pairs than this: stop, not converged
  bool IsValid(std::string* error) const;
};

struct IcpResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  int iterations = 0;
  bool converged = false;
  size_t pairs = 0;      // pairs within the final correspondence distance
  double rms = 0;        // RMS distance of those pairs
};

// Closest-point queries on a fixed model (exact, k-d tree). Copying is deleted.
class ModelIndex {
 public:
  explicit ModelIndex(std::vector<Eigen::Vector3f> model);
  ~ModelIndex();
  ModelIndex(const ModelIndex&) = delete;
  ModelIndex& operator=(const ModelIndex&) = delete;
  // Index and squared distance of the model point closest to p; false for an empty model.
  bool Nearest(const Eigen::Vector3f& p, size_t* index, float* distance_sq) const;
  const std::vector<Eigen::Vector3f>& points() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

IcpResult Icp(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& initial,
              const IcpOptions& options);

// Pairs within `max_distance` after moving scene by T, and their RMS distance.
void ClosestPointStats(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T,
                       double max_distance, size_t* pairs, double* rms);

}  // namespace combwatch::register3d
