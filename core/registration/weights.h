// Bee weight maps: how much each pixel may count in registration.
//
// heatmap (bee confidence, 8-bit, v/255) -> mask = confidence > threshold ->
// Euclidean distance of every pixel to the nearest bee pixel (distance
// transform of the inverted mask) -> clip at clip_px -> divide by clip_px ->
// square. Comb far from any bee weighs 1; bee pixels weigh 0; the squared ramp
// discounts the blurred, half-hidden margin around a bee. The pair weight is
// the minimum of both frames' maps (the KLT forms it after warping).
#pragma once

#include <string>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/enum_names.h"

namespace combwatch {

enum class WeightScheme {
  kNone,      // every pixel weighs 1 (the heatmap is ignored)
  kBinary,    // 1 off bees, 0 on bees
  kDistance,  // the clipped, normalised, squared distance transform
};

inline constexpr EnumName<WeightScheme> kWeightSchemeNames[] = {
    {WeightScheme::kNone, "none"}, {WeightScheme::kBinary, "binary"}, {WeightScheme::kDistance, "distance"}};
constexpr std::span<const EnumName<WeightScheme>> EnumNames(WeightScheme) { return kWeightSchemeNames; }
inline const char* WeightSchemeName(WeightScheme v) { return NameOf(v); }
inline bool ParseWeightScheme(const std::string& name, WeightScheme* out) { return ParseEnum(name, out); }

struct WeightOptions {
  WeightScheme scheme = WeightScheme::kDistance;
  double threshold = 0.2;  // bee confidence above which a pixel is bee
  double clip_px = 50;     // distance (image pixels) past which comb weighs 1
  bool square = true;

  bool IsValid(std::string* error) const;
};

// heatmap: CV_8UC1. Returns CV_32FC1 in [0, 1] of the same size; for kNone an
// all-ones map.
cv::Mat BeeWeightFromHeatmap(const cv::Mat& heatmap, const WeightOptions& options);

// Share of pixels the heatmap marks as bee (confidence > threshold) inside `roi`
// (the whole image when empty).
double BeeShare(const cv::Mat& heatmap, double threshold, const cv::Rect& roi = cv::Rect());

// Share of a pair's overlap (frame j sampled on a 4-px lattice, mapped into
// frame i by T_ij) that either heatmap (CV_8UC1) marks as bee: the occlusion
// of the pair. 0 when the frames do not overlap.
double PairBeeShare(const cv::Mat& heat_i, const cv::Mat& heat_j, const Affine2& T_ij, double threshold);

}  // namespace combwatch
