// Preprocessing of one frame for registration, done once per frame and shared
// by every pair the frame is in.
//
// CLAHE on the raw 8- or 16-bit image, scaling to float [0, 1] by the bit
// depth's maximum (so 8- and 16-bit frames of the same scene give the same
// numbers), a pyramid with scale 0.5 between levels (cv::pyrDown: pixel k of
// level l+1 sits on pixel 2k of level l, so level-l coordinates are level-0
// coordinates / 2^l with the pixel-centre origin), a light Gaussian per level,
// 3x3 Sobel gradients / 8 per level (the slope per pixel), and their level-0
// magnitude, used by the acceptance error E_grad.
#pragma once

#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/result.h"
#include "core/enum_names.h"

namespace combwatch {

enum class ContrastMethod {
  // OpenCV CLAHE (the reference method). Its tile grid is fixed to the image,
  // so one piece of comb gets a different mapping in two overlapping frames:
  // a bias of about 0.1 px on clean synthetic pairs.
  kClahe,
  // Local contrast normalisation (I - G*I) / sqrt(G*(I - G*I)^2 + eps) with a
  // Gaussian G of local_sigma_px, mapped to [0, 1]. It equalises lighting the
  // way CLAHE does but is shift-covariant, so it adds no bias.
  kLocal,
  kNone,
};
inline constexpr EnumName<ContrastMethod> kContrastMethodNames[] = {
    {ContrastMethod::kClahe, "clahe"}, {ContrastMethod::kLocal, "local"}, {ContrastMethod::kNone, "none"}};
constexpr std::span<const EnumName<ContrastMethod>> EnumNames(ContrastMethod) { return kContrastMethodNames; }
inline const char* ContrastMethodName(ContrastMethod v) { return NameOf(v); }
inline bool ParseContrastMethod(const std::string& name, ContrastMethod* out) { return ParseEnum(name, out); }

struct PreprocessOptions {
  ContrastMethod contrast = ContrastMethod::kLocal;
  double local_sigma_px = 24.0;
  double clahe_clip_limit = 2.0;
  int clahe_tile_grid = 8;       // tiles per axis
  double smooth_sigma_px = 1.0;  // Gaussian applied on every level before gradients; 0 = none
  int levels = 3;                // pyramid levels built (>= the most any KLT call uses)

  bool IsValid(std::string* error) const;
};

struct PyramidLevel {
  double scale = 1.0;  // level pixels per level-0 pixel
  cv::Mat image;       // CV_32FC1, [0, 1], smoothed
  cv::Mat gx, gy;      // CV_32FC1, Sobel / 8 = d image / d pixel
  cv::Mat weight;      // CV_32FC1 bee weight at this level, or empty
};

struct PreparedFrame {
  std::vector<PyramidLevel> levels;  // [0] is full resolution
  cv::Mat grad_mag;                  // level 0, CV_32FC1, Sobel magnitude / 8 (d image / d pixel)
  int width() const { return levels.empty() ? 0 : levels[0].image.cols; }
  int height() const { return levels.empty() ? 0 : levels[0].image.rows; }
  bool has_weight() const { return !levels.empty() && !levels[0].weight.empty(); }
  size_t bytes() const;  // memory held
};

// image: CV_8UC1 or CV_16UC1. weight: empty or CV_32FC1 in [0, 1] of the image size.
Result<PreparedFrame> PrepareFrame(const cv::Mat& image, const cv::Mat& weight, const PreprocessOptions& options);

}  // namespace combwatch
