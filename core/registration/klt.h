// Weighted inverse-compositional affine KLT (Baker & Matthews) for one pair.
//
// What it measures: T_ij, the affine taking pixels of image j to pixels of
// image i (SCAN_FORMAT.md), started from the odometry prediction. Frame j is
// the template: its gradients, steepest-descent images and pixel selection are
// computed once per level; frame i is sampled through the current T_ij. Only
// template pixels that T_init maps inside frame i (the overlap odometry
// predicts) take part.
//
// Weights: the prior pair weight is min(w_j(x), w_i(T_init x)) from the bee
// weight maps (weights.h), when the frames carry them. With `robust` on, the
// KLT also re-weights by its own photometric residuals, block-wise (a bee is a
// blob, not a pixel): Huber first (wide basin), then Tukey's biweight once the
// Huber stage converged (bees moved between the frames get weight 0). The
// robust scale is a low quantile of the block residuals, so it stays put with
// most of the overlap covered. A photometric gain and bias is estimated along.
//
// Success (the thesis criterion, plus guards against locking onto bees):
// converged at full resolution within fewer than max_iterations iterations
// (all levels counted), E_grad < max_e_grad, at least min_inlier_share of
// the overlap agreeing with the result and min_unchanged_share of it showing
// unchanged content, and the result determined to
// max_predicted_error_px anywhere on the frame, by a cluster-robust
// covariance (pixels that survive the bee weights clustered in one corner
// leave the affine part free to swing; residuals that pull one way over a
// bee-sized region are one piece of evidence, not hundreds).
//
// E_grad: G = |Sobel| / 8 of the preprocessed (CLAHE, [0,1]) images, that is
// the intensity slope per pixel, so 8- and 16-bit frames agree. Over the
// overlap, with weights w (prior x robust),
//     E_grad = sum w |G_i(T x) - G_j(x)| / sum w (G_i(T x) + G_j(x)),
// a normalised L1 distance, independent of the comb's contrast too: 0 for
// identical gradient images, about 0.5 for two unrelated images (exponentially
// distributed magnitudes: E|X - Y| = E X), 1 for disjoint edges.
#pragma once

#include <string>

#include "core/affine.h"
#include "core/enum_names.h"
#include "core/image/preprocess.h"

namespace combwatch {

struct KltOptions {
  int levels = 1;             // pyramid levels used, coarsest first; 1 = full resolution only
  int max_iterations = 50;    // budget over all levels; success needs convergence in fewer
  double convergence_px = 0.02;  // update smaller than this (max corner motion, level px) = converged
  double max_e_grad = 0.25;
  bool robust = true;         // model-free re-weighting by photometric residuals
  double min_inlier_share = 0.2;
  // At least this share of the overlap must show the same content in both
  // frames (1 - changed_share): a pair seen through a bee carpet is no
  // measurement of the gantry. bench/safety_sweep.sh (26 runs: sim small/dense seeds
  // 1-5 with and without heatmaps, BeesBook 2015/2016 at three tile sizes):
  // 0.1 let wrong pairs through in 3 BeesBook scans, 0.15 and 0.2 in none,
  // and 0.15 keeps more right pairs (2016 at 960x540: 96 % against 81 %).
  double min_unchanged_share = 0.15;
  // The estimate must be determined to this (2 sigma, anywhere on the frame,
  // cluster-robust: see predicted_error_px). On right pairs of
  // bench/carpet_sweep.sh the actual error was at most 2.65 times the
  // prediction in 99 % of cases, so 0.4 keeps a right pair's promise of 1 px.
  // Under a bee carpet the bees can leave the translation right at the
  // overlap and pull the affine part 0.2-0.4 % off, 1-1.6 px at the far
  // corners; those pairs predicted 0.41-0.84 px, and three of them could
  // close a triangle. With the textbook covariance and 0.5 the sweep
  // accepted 28 of them.
  double max_predicted_error_px = 0.4;
  // Cluster size of the robust covariance, px at full resolution: about a
  // bee's width at the BeesBook scale (cells 75 px), 4x4 robust-weight blocks.
  int cluster_px = 64;
  // false: the textbook sigma^2 H^-1 instead (the mapping job's edges, whose
  // limits were measured with it and whose pose graph weighs them robustly).
  bool robust_covariance = true;
  // Fit the translation alone first at every level, then free the affine
  // part on the finest level; when the affine fit is not determined (see
  // max_predicted_error_px) the translation fit is the measurement
  // (KltResult::model). Under a bee carpet the bees pull the affine part
  // while the translation holds: 2015 BeesBook 960x540 pairs from 5 px off,
  // 200 pairs, 65 % within 1 px translation-only against 8 % affine.
  bool translation_first = true;
  int block_px = 16;          // robust-weight block size at full resolution
  // Pixel selection budget (best gradient per grid cell) at full resolution;
  // coarse levels use a quarter. 60 000 against 150 000: 960x540 sim pairs
  // 16.5 -> 11.0 ms in a scan, median error 0.018 -> 0.039 px, the same
  // wrong-pair count in bench/safety_sweep.sh.
  int max_pixels_per_level = 60000;
  double overlap_margin_px = 2;
  double min_overlap_px2 = 2000;  // smaller predicted overlaps fail immediately

  bool IsValid(std::string* error) const;
};

// What a pair's T measures: the full affine, or the translation alone (its
// linear part is the identity) when the affine fit was not determined.
enum class KltModel { kAffine, kTranslation };
inline constexpr EnumName<KltModel> kKltModelNames[] = {{KltModel::kAffine, "affine"},
                                                        {KltModel::kTranslation, "translation"}};
constexpr std::span<const EnumName<KltModel>> EnumNames(KltModel) { return kKltModelNames; }

struct KltResult {
  bool success = false;
  // Every test of the criterion but max_predicted_error_px: the overlap
  // agrees, though the fit may be loose away from it. Such a pair can witness
  // a triangle (its closure is measured over the three-way overlap) without
  // being accepted itself.
  bool aligned = false;
  bool converged = false;
  int iterations = 0;
  double e_grad = 1.0;         // acceptance error (see above)
  double inlier_share = 0.0;   // share of the overlap the robust weights keep (1 without robust)
  double overlap_share = 0.0;  // share of frame j inside frame i under T
  // Share of the overlap whose content changed between the frames (residual
  // above half the local contrast): the model-free occlusion estimate.
  double changed_share = 0.0;
  // Predicted error anywhere on the frame (2 sigma over a 3x3 grid, px) from
  // the cluster-robust covariance; large when the usable pixels cluster in
  // one place or when whole regions of residuals pull one way (moving bees).
  double predicted_error_px = 0.0;
  KltModel model = KltModel::kAffine;
  Affine2 T;                   // T_ij; the last iterate when not successful
  std::string failure;         // why not, empty on success
  int pixels = 0;              // template pixels used at full resolution
};

// fi, fj prepared with at least options.levels levels.
KltResult RegisterPair(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& T_init,
                       const KltOptions& options);

// E_grad of a given T_ij over the overlap with the prior weights only.
double GradientError(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& T_ij);

}  // namespace combwatch
