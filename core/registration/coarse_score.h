// The cheap score of a candidate T_ij on one coarse pyramid level, for global
// searches (the bee colony) that evaluate thousands of candidates per pair.
//
// It is the acceptance error E_grad of klt.h, computed on pyramid level
// `level` instead of level 0: G = |(gx, gy)| of the level (the slope per
// level pixel of the smoothed, contrast-normalised image), and over the
// template pixels x of frame j that T_ij maps inside frame i,
//     E = sum w |G_i(T x) - G_j(x)| / sum w (G_i(T x) + G_j(x)),
// with w = min(w_j(x), w_i(T x)) from the level's bee weight maps when both
// frames carry them, else 1. Lower is better: about 0 for the right
// transform, about 0.5 for unrelated content.
//
// A candidate whose overlap (in level-0 px^2) is below min_overlap_px2, or
// whose overlap carries almost no weight, scores 1 (the worst): a sliver of
// overlap matches something by chance, so it must never win.
//
// The gradient magnitudes are smoothed with a Gaussian of smooth_sigma_px
// (level pixels) before scoring: comb walls are a pixel or two thick at a
// coarse level, so the unsmoothed score has basins that narrow around every
// lattice position and a sampling search steps over them.
//
// The gradient magnitudes of the level are computed once at construction;
// Score() is const and thread-safe. The frames must outlive the scorer.
#pragma once

#include <string>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/image/preprocess.h"

namespace combwatch {

struct CoarseScore {
  double e_grad = 1.0;        // the score (1 when the overlap is too small)
  double overlap_px2 = 0.0;   // overlap area in level-0 pixels^2
  double weight_share = 0.0;  // sum of w over the overlap / overlap samples
};

class CoarseGradientScorer {
 public:
  // level must exist in both frames (checked by Valid()).
  CoarseGradientScorer(const PreparedFrame& fi, const PreparedFrame& fj, int level, double min_overlap_px2,
                       double smooth_sigma_px = 0.0);
  CoarseGradientScorer(const CoarseGradientScorer&) = delete;
  CoarseGradientScorer& operator=(const CoarseGradientScorer&) = delete;

  // False with a reason when the frames lack the level or are empty.
  bool Valid(std::string* error) const;
  // T_ij in level-0 pixels (it is scaled to the level inside).
  CoarseScore Score(const Affine2& T_ij) const;
  int level() const { return level_; }
  double scale() const { return scale_; }

 private:
  const PyramidLevel* li_ = nullptr;
  const PyramidLevel* lj_ = nullptr;
  cv::Mat gi_, gj_;  // CV_32FC1 gradient magnitudes of the level
  int level_ = 0;
  double scale_ = 1.0;
  double min_overlap_px2_ = 0.0;
  bool weighted_ = false;
  std::string invalid_;
};

}  // namespace combwatch
