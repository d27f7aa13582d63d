// The speed and accuracy benchmark of one intra-row pair: our KLT against
// OpenCV's findTransformECC (MOTION_AFFINE) on the same simulated pairs, same
// start, same predicted overlap, single thread, in one run. Timings include
// everything each method needs from the raw 8-bit frames (for ours: CLAHE,
// pyramid, gradients of both frames, registration).
#pragma once

#include <cstdint>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/result.h"

namespace combwatch::bench {

struct PairBenchOptions {
  std::vector<cv::Size> sizes{{960, 540}, {1920, 1080}};
  int pairs = 8;               // per size
  double init_error_px = 4.0;  // odometry-like start error (uniform in a disc), at 1920 px width; scaled with size
  double bee_coverage = 0.3;
  bool ecc = true;
  uint64_t seed = 11;
};

struct PairBenchRow {
  cv::Size size;
  int pairs = 0;
  double ours_ms = 0, ecc_ms = 0;  // mean per isolated pair (ours: preparing both frames)
  double prepare_ms = 0;           // ours: preparing one frame
  // Ours inside a scan: every frame is prepared once and serves all its pairs,
  // so an adjacent pair costs one preparation plus the registration.
  double InScanMs() const { return ours_ms - prepare_ms; }
  double ours_median_error_px = 0, ecc_median_error_px = 0;
  int ours_accepted = 0, ours_right = 0, ecc_right = 0;  // right: within 1 px
  double Ratio() const { return ours_ms > 0 ? ecc_ms / ours_ms : 0; }
  double InScanRatio() const { return InScanMs() > 0 ? ecc_ms / InScanMs() : 0; }
};

Result<std::vector<PairBenchRow>> RunPairBench(const PairBenchOptions& options);

// The ECC baseline: findTransformECC (MOTION_AFFINE, 50 iterations, eps 1e-4,
// Gaussian 5) from `init`, template j and input i so the warp is T_ij itself,
// masked to the overlap `init` predicts. The last iterate when ECC throws.
Affine2 EccFromStart(const cv::Mat& tile_i, const cv::Mat& tile_j, const Affine2& init);
std::string FormatPairBench(const std::vector<PairBenchRow>& rows);

}  // namespace combwatch::bench
