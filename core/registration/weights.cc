#include "core/registration/weights.h"

#include <array>
#include <cassert>
#include <cmath>
#include <cstdint>
#include <sstream>

#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

// 255 where the heatmap marks a bee (v / 255 > threshold), 0 elsewhere. A
// lookup table keeps the comparison exactly the documented one for every
// 8-bit value (cv::threshold floors a fractional threshold first).
cv::Mat BeeMask(const cv::Mat& heatmap, double threshold) {
  cv::Mat lut(1, 256, CV_8UC1);
  for (int v = 0; v < 256; ++v) lut.at<uint8_t>(v) = (v / 255.0 > threshold) ? 255 : 0;
  cv::Mat mask;
  cv::LUT(heatmap, lut, mask);
  return mask;
}

std::string Describe(double value) {
  std::ostringstream out;
  out << value;
  return out.str();
}

}  // namespace

bool WeightOptions::IsValid(std::string* error) const {
  std::string message;
  if (scheme != WeightScheme::kNone && scheme != WeightScheme::kBinary && scheme != WeightScheme::kDistance) {
    message = "scheme must be one of none, binary, distance";
  } else if (!(threshold >= 0.0 && threshold < 1.0)) {  // also rejects NaN
    message = "threshold must be in [0, 1), got " + Describe(threshold);
  } else if (!(clip_px > 0.0 && std::isfinite(clip_px))) {
    message = "clip_px must be a finite number > 0, got " + Describe(clip_px);
  }
  if (message.empty()) return true;
  if (error != nullptr) *error = "WeightOptions: " + message;
  return false;
}

cv::Mat BeeWeightFromHeatmap(const cv::Mat& heatmap, const WeightOptions& options) {
  cv::Mat ones(heatmap.size(), CV_32FC1, cv::Scalar(1.0f));
  if (options.scheme == WeightScheme::kNone || heatmap.empty()) return ones;
  // Heatmaps reach here from LoadHeatmap or a HeatmapProvider, both of which
  // guarantee CV_8UC1; anything else is a bug upstream. Release builds then
  // weigh every pixel alike, as if there were no heatmap.
  assert(heatmap.type() == CV_8UC1);
  if (heatmap.type() != CV_8UC1) return ones;

  const cv::Mat bee = BeeMask(heatmap, options.threshold);
  if (cv::countNonZero(bee) == 0) return ones;

  cv::Mat comb;  // 255 off bees, 0 on bees
  cv::bitwise_not(bee, comb);
  cv::Mat weight;
  if (options.scheme == WeightScheme::kBinary) {
    comb.convertTo(weight, CV_32FC1, 1.0 / 255.0);
    return weight;
  }

  // Distance of every comb pixel to the nearest bee pixel (the nearest zero of
  // `comb`); bee pixels get 0. DIST_MASK_PRECISE makes it the exact Euclidean
  // distance rather than a chamfer approximation.
  cv::Mat distance_px;
  cv::distanceTransform(comb, distance_px, cv::DIST_L2, cv::DIST_MASK_PRECISE, CV_32F);
  cv::min(distance_px, options.clip_px, distance_px);
  distance_px.convertTo(weight, CV_32FC1, 1.0 / options.clip_px);
  if (options.square) cv::multiply(weight, weight, weight);
  return weight;
}

double BeeShare(const cv::Mat& heatmap, double threshold, const cv::Rect& roi) {
  if (heatmap.empty()) return 0.0;
  assert(heatmap.type() == CV_8UC1);
  if (heatmap.type() != CV_8UC1) return 0.0;
  const cv::Rect image(0, 0, heatmap.cols, heatmap.rows);
  const cv::Rect area = roi.empty() ? image : (roi & image);
  if (area.empty()) return 0.0;
  const cv::Mat bee = BeeMask(heatmap(area), threshold);
  return static_cast<double>(cv::countNonZero(bee)) / static_cast<double>(area.area());
}

double PairBeeShare(const cv::Mat& heat_i, const cv::Mat& heat_j, const Affine2& t, double threshold) {
  const int thr = int(std::floor(threshold * 255.0));
  size_t inside = 0, bee = 0;
  for (int v = 0; v < heat_j.rows; v += 4) {
    const uint8_t* hj = heat_j.ptr<uint8_t>(v);
    for (int u = 0; u < heat_j.cols; u += 4) {
      double x, y;
      t.Apply(u, v, &x, &y);
      const int xi = int(std::lround(x)), yi = int(std::lround(y));
      if (xi < 0 || yi < 0 || xi >= heat_i.cols || yi >= heat_i.rows) continue;
      ++inside;
      if (hj[u] > thr || heat_i.at<uint8_t>(yi, xi) > thr) ++bee;
    }
  }
  return inside ? double(bee) / double(inside) : 0.0;
}

}  // namespace combwatch
