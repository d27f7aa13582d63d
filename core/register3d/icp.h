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

#include <limits>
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
  // Point-to-plane (the model's normals, EstimateNormals) instead of point-to-point.
  bool point_to_plane = false;
  // Planar motion only: rotation about y and translation in x and z (the robot's).
  bool planar = false;
  // Trimmed ICP (Chetverikov et al. 2002): each iteration keeps the xi * N
  // closest pairs of the N scene points, xi minimising e(xi) / xi^(1 + trim_lambda)
  // over [min_overlap, 1] (e: their mean squared distance), so the part of the
  // scene the model never saw does not pull the fit towards more overlap.
  bool trimmed = false;
  double min_overlap = 0.05;
  double trim_lambda = 2;
  bool IsValid(std::string* error) const;
};

struct IcpResult {
  Eigen::Matrix4d transform = Eigen::Matrix4d::Identity();
  int iterations = 0;
  bool converged = false;
  size_t pairs = 0;      // pairs within the final correspondence distance
  double rms = 0;        // RMS distance of those pairs
  double overlap = 1;    // trimmed: the last xi
};

// Closest-point queries on a fixed model (exact, k-d tree). Copying is deleted.
class ModelIndex {
 public:
  explicit ModelIndex(std::vector<Eigen::Vector3f> model);
  ~ModelIndex();
  ModelIndex(const ModelIndex&) = delete;
  ModelIndex& operator=(const ModelIndex&) = delete;
  // Index and squared distance of the model point closest to p, if it lies
  // within max_distance_sq (inclusive); false otherwise and for an empty
  // model. The bound prunes the search: a caller that drops pairs beyond a
  // distance should pass it. Within it, the point is the unbounded query's.
  bool Nearest(const Eigen::Vector3f& p, size_t* index, float* distance_sq,
               float max_distance_sq = std::numeric_limits<float>::infinity()) const;
  // Indices of the (up to) k model points closest to p, nearest first.
  std::vector<uint32_t> Neighbours(const Eigen::Vector3f& p, size_t k) const;
  const std::vector<Eigen::Vector3f>& points() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Trimmed-ICP objective of scene moved by T: psi = e(xi) / xi^(1 + lambda) at the
// minimising xi (pairs within max_distance, sorted by distance). Lower is a
// better fit of a consistent overlap; *xi gets the overlap share.
double TrimmedObjective(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T,
                        double max_distance, double min_overlap, double lambda, double* xi);

// Unit surface normal at each of `at`: the least principal axis of its k
// nearest model points (sign arbitrary; zero where fewer than 3 neighbours).
// With `roughness`, also the RMS distance of those neighbours from their plane
// (sqrt of the least eigenvalue of their covariance): sensor noise plus the
// surface's own relief at the neighbourhood's scale.
std::vector<Eigen::Vector3f> EstimateNormals(const ModelIndex& model, const std::vector<Eigen::Vector3f>& at, size_t k = 12,
                                             std::vector<float>* roughness = nullptr);

// With point_to_plane, `model_normals` (EstimateNormals of model.points(), one
// per model point) saves estimating them again; null: estimated here.
IcpResult Icp(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& initial,
              const IcpOptions& options, const std::vector<Eigen::Vector3f>* model_normals = nullptr);

// The consensus of search.h at full resolution: each scene point moved by T
// against its exact closest model point m (k-d tree) and m's normal n, with
// d = q - m: no evidence when |d| >= reach; contradicted when |n.d| >=
// inlier_distance; supported when also |d - n (n.d)| < tangential_limit;
// otherwise (on the model's plane past its edge) no evidence.
// score = (contradicted - supported) / scene.size(): lower is better.
struct ConsensusCount {
  size_t supported = 0, contradicted = 0;
  double score = 0;
};
ConsensusCount FullConsensus(const ModelIndex& model, const std::vector<Eigen::Vector3f>& model_normals,
                             const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T, double inlier_distance,
                             double tangential_limit, double reach);

// Pairs within `max_distance` after moving scene by T, and their RMS distance.
void ClosestPointStats(const ModelIndex& model, const std::vector<Eigen::Vector3f>& scene, const Eigen::Matrix4d& T,
                       double max_distance, size_t* pairs, double* rms);

}  // namespace combwatch::register3d
