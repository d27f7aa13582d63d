// Two-view registration cases cut from one real scan, shared by the tests and
// the benchmark.
//
// MakeViewPair splits a cloud along x at two quantiles so that the two views
// share `overlap_fraction` of the surface (|A and B| / |A or B| counted in
// occupied voxels; or of the points, OverlapMeasure::kPoints), moves the
// second view by the inverse of a random planar truth (rotation about y of
// min..max degrees either way, translation of translation_fraction * extent in
// a random direction in x-z), and adds Gaussian sensor noise to both. The
// truth takes scene points into the model's frame, as Register3d's result.
// PerturbedMotion draws a predicted motion off the truth by uniform errors.
#pragma once

#include <cstdint>
#include <random>

#include <Eigen/Core>

#include "core/pointcloud/pointcloud.h"
#include "core/register3d/register3d.h"
#include "core/result.h"

namespace combwatch::bench3d {

// What overlap_fraction is a share of: the surface (occupied voxels of side
// surface_cell_fraction * extent) or the raw points (sensitive to scan density).
enum class OverlapMeasure { kSurface, kPoints };

struct ViewPairOptions {
  double overlap_fraction = 0.2;
  OverlapMeasure overlap_measure = OverlapMeasure::kSurface;
  double surface_cell_fraction = 1.0 / 128;
  double min_rotation_deg = 30, max_rotation_deg = 90;
  double translation_fraction = 0.3;
  double noise_fraction = 0.002;  // sigma, of the extent
  size_t max_points = 60000;      // random subsample of the input first (0 = all)
  uint64_t seed = 1;
};

struct ViewPair {
  pointcloud::PointCloud model, scene;
  Eigen::Matrix4d truth = Eigen::Matrix4d::Identity();  // scene -> model
  register3d::PlanarMotion truth_motion;
  double extent = 0;  // the full cloud's bounding-box diagonal
};

Result<ViewPair> MakeViewPair(const pointcloud::PointCloud& full, const ViewPairOptions& options);

struct StartOptions {
  double theta_error_deg = 15;       // uniform in +-
  double translation_error_fraction = 0.08;  // each of tx, tz uniform in +- this * extent
};
register3d::PlanarMotion PerturbedMotion(const ViewPair& pair, const StartOptions& options, std::mt19937_64& rng);

// Success as the issue states it: rotation error < 2 degrees, translation error < 2% of extent.
bool Succeeded(const Eigen::Matrix4d& estimate, const ViewPair& pair, double* rotation_deg = nullptr,
               double* translation = nullptr);

}  // namespace combwatch::bench3d
