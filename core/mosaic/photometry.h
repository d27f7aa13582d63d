// Photometric consistency of a mosaic: a gain and an offset per frame and a
// radial vignetting common to the camera, estimated from the overlaps.
//
// Model: frame k images comb brightness L at its pixel (u, v) as
//   I = g_k * V(r) * L + o_k,  V(r) = 1 + k1 r^2 + k2 r^4,
// r the distance from the image centre over the half-diagonal (1 at the
// corners). The estimate makes L agree between every pair of frames that
// overlap under the poses: each frame is shrunk to a thumbnail once (about
// 160 px wide), each frame is paired with its nearest overlapping neighbour in
// each of eight directions, and up to `samples_per_pair` thumbnail pixels of
// the overlap give a residual. Gauss-Newton with robust weights
// (threshold from the residuals' MAD, so moving bees, which differ between
// the views, get Cauchy weights) and a weak prior towards g = 1, o = 0 that
// fixes the gauge and holds frames without neighbours. The residual of a
// sample is in frame i's raw grey levels (frame j's level carried into frame
// i through the model), so no common gain or vignetting can shrink it. An
// estimate that does not lower the overlaps' robust residual to 0.9 of the
// raw one is dropped for the identity (Photometry::identity_kept). Where the scan has
// heatmaps, thumbnail pixels near a bee (heat > 0.1 in the shrunk map) are not
// sampled. Near-black and saturated pixels are not sampled either.
//
// Correct() maps a raw grey level to the common brightness, rescaled so that
// the corrected samples have the raw samples' mean and spread (a mosaic stays
// in the camera's grey range). Geometry is untouched: this changes grey levels
// only.
#pragma once

#include <cstddef>
#include <optional>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

struct PhotometryOptions {
  int thumbnail_width = 160;   // px; frames are shrunk by a whole factor to about this
  int samples_per_pair = 96;   // thumbnail pixels of each overlap
  int iterations = 10;         // Gauss-Newton steps
  double prior_weight = 1e-2;  // relative to one sample, per frame, towards g = 1, o = 0
  bool vignetting = true;      // estimate k1, k2 (else V = 1)
  int threads = 1;             // frames decoded in parallel
  bool IsValid(std::string* error) const;
};

struct Photometry {
  int width = 0, height = 0;  // frame size the model is for
  struct Frame {
    double gain = 1, offset = 0;
    // A grey line after the common output line: another scan's frame matched
    // to the reference mosaic it is fused into (FuseMaps); 1, 0 otherwise.
    double out_scale = 1, out_shift = 0;
    bool estimated = false;  // had at least one overlap with samples
  };
  std::vector<Frame> frames;  // parallel to scan.frames
  double k1 = 0, k2 = 0;
  double out_gain = 1, out_offset = 0;  // corrected = out_gain * L + out_offset

  // Fit figures: robust RMS (1.4826 MAD) of the pair residuals in grey levels,
  // with the identity model and with the estimate.
  size_t pairs = 0, samples = 0;
  double residual_before = 0, residual_after = 0;
  // The estimate left residual_after above 0.9 residual_before (it does not
  // explain the overlaps: a bee carpet, not light), so the identity model is
  // kept: raw grey levels.
  bool identity_kept = false;

  double Vignetting(double u, double v) const;
  // The corrected 8-bit frame (CV_8UC1) of frame k from its raw image (8 or
  // 16 bit, width x height). Thread-safe.
  cv::Mat Correct(size_t k, const cv::Mat& raw) const;

  // 1 / V per frame pixel (CV_32F); EstimatePhotometry fills it, and a
  // Photometry built by hand calls BuildTables() after setting k1, k2.
  cv::Mat inverse_vignetting;
  void BuildTables();
};

// The upper median of v (0 when empty), and 1.4826 times the median absolute
// value: the robust scale of residuals the photometry and fuse's grey lines use.
double Median(std::vector<double> v);
double RobustRms(const std::vector<double>& residuals);

// Frames with a pose (nullopt: left out, identity model) are thumbnailed and
// paired. An error when an option is invalid; unreadable frames are skipped
// and reported in `issues` (may be null).
Result<Photometry> EstimatePhotometry(const Scan& scan, const std::vector<std::optional<Affine2>>& poses,
                                      const PhotometryOptions& options, std::vector<ScanIssue>* issues = nullptr);

}  // namespace combwatch
