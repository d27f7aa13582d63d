// Comparison of a diagnosis with a scan's truth.csv (simulated or synthetic
// scans): how far each measured T_ij is from the true T_i^-1 T_j, anywhere on
// the frame (the largest displacement of a 3x3 grid over the image, px).
#pragma once

#include <map>
#include <string>
#include <vector>

#include "core/affine.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"

namespace combwatch {

struct PairError {
  int i = 0, j = 0, step = 1;
  bool success = false;
  double occlusion = 0;
  double error_px = 0;             // measured T_ij against truth
  double odometry_error_px = 0;    // the odometry start against truth
};

struct Evaluation {
  std::vector<PairError> pairs;
  size_t adjacent = 0, accepted = 0, accepted_wrong = 0;  // wrong: error > wrong_px
  size_t right = 0;            // adjacent pairs whose measured T is within wrong_px, accepted or not
  size_t accepted_right = 0;
  size_t visible = 0, visible_accepted = 0;               // occlusion <= visible_occlusion
  Stats accepted_error;    // px, accepted adjacent pairs
  Stats odometry_error;    // px, every adjacent pair
  double max_accepted_error = 0;
  double wrong_px = 1.0;
  std::string ToText() const;
};

// Comparison of a map's poses (poses.csv of `combwatch map`) with truth.csv:
// per frame, the RMS over the 3x3 grid of the pose relative to the reference
// frame (the first mapped frame, the map's fixed node) against the true
// relative pose (RelativePoseErrorPx), for the odometry poses and the map;
// and after the best global affine fit of each to the truth.
struct PoseEvaluation {
  int reference_index = 0;  // frames.csv index of the reference frame
  size_t frames = 0;        // frames compared (mapped, positioned, with truth)
  double odometry_rms_px = 0, map_rms_px = 0;  // RMS over frames
  double odometry_max_px = 0, map_max_px = 0;  // worst frame
  // The same after the one affine that best fits all poses to the truth: a
  // map's global scale, rotation and shear are not observable from its
  // images (frame 0's own camera jitter sets them), its shape is.
  double odometry_aligned_rms_px = 0, map_aligned_rms_px = 0;
  double odometry_aligned_max_px = 0, map_aligned_max_px = 0;
  std::string ToText() const;
};

Result<PoseEvaluation> EvaluatePoses(const Scan& scan, const std::map<int, Affine2>& map_poses);

Result<Evaluation> Evaluate(const Scan& scan, const Diagnosis& diagnosis, double wrong_px = 1.0,
                            double visible_occlusion = 0.6);

}  // namespace combwatch
