#include "core/registration/coarse_score.h"

#include "core/registration/row_interval.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

inline float Bilinear(const cv::Mat& img, float x, float y) {
  const int x0 = int(x), y0 = int(y);
  const float fx = x - float(x0), fy = y - float(y0);
  const float* r0 = img.ptr<float>(y0) + x0;
  const float* r1 = r0 + img.step1();
  const float top = r0[0] + fx * (r0[1] - r0[0]);
  const float bottom = r1[0] + fx * (r1[1] - r1[0]);
  return top + fy * (bottom - top);
}

// Columns [u0, u1] of template row v that t maps inside [0, w-1) x [0, h-1)
// (the bilinear sampler's domain, kept a hair inside).
bool RowSpan(const Affine2& t, int v, int template_w, int w, int h, int* u0, int* u1) {
  return RowInterval(t, v, template_w, 0.0, w - 1 - 1e-3, 0.0, h - 1 - 1e-3, u0, u1);
}

cv::Mat Magnitude(const PyramidLevel& l, double sigma) {
  cv::Mat m;
  cv::magnitude(l.gx, l.gy, m);
  if (sigma > 0) cv::GaussianBlur(m, m, cv::Size(), sigma, sigma, cv::BORDER_REPLICATE);
  return m;
}

}  // namespace

CoarseGradientScorer::CoarseGradientScorer(const PreparedFrame& fi, const PreparedFrame& fj, int level,
                                           double min_overlap_px2, double smooth_sigma_px)
    : level_(level), min_overlap_px2_(min_overlap_px2) {
  if (level < 0 || level >= int(fi.levels.size()) || level >= int(fj.levels.size())) {
    invalid_ = "score level " + std::to_string(level) + " not in the prepared frames (" +
               std::to_string(std::min(fi.levels.size(), fj.levels.size())) + " levels)";
    return;
  }
  li_ = &fi.levels[level];
  lj_ = &fj.levels[level];
  if (li_->image.cols < 2 || li_->image.rows < 2 || lj_->image.cols < 2 || lj_->image.rows < 2) {
    invalid_ = "score level " + std::to_string(level) + " is smaller than 2x2 pixels";
    return;
  }
  scale_ = lj_->scale;
  gi_ = Magnitude(*li_, smooth_sigma_px);
  gj_ = Magnitude(*lj_, smooth_sigma_px);
  weighted_ = !li_->weight.empty() && !lj_->weight.empty();
}

bool CoarseGradientScorer::Valid(std::string* error) const {
  if (invalid_.empty()) return true;
  if (error) *error = invalid_;
  return false;
}

CoarseScore CoarseGradientScorer::Score(const Affine2& T_ij) const {
  CoarseScore out;
  if (!invalid_.empty()) return out;
  const double s = scale_;
  const Affine2 t{T_ij.a, T_ij.b, T_ij.tx * s, T_ij.c, T_ij.d, T_ij.ty * s};
  const int w = gj_.cols, h = gj_.rows;
  double num = 0, den = 0, wsum = 0;
  size_t samples = 0;
  for (int v = 0; v < h; ++v) {
    int u0, u1;
    if (!RowSpan(t, v, w, gi_.cols, gi_.rows, &u0, &u1)) continue;
    const float* gjr = gj_.ptr<float>(v);
    const float* wjr = weighted_ ? lj_->weight.ptr<float>(v) : nullptr;
    float x = float(t.a * u0 + t.b * v + t.tx), y = float(t.c * u0 + t.d * v + t.ty);
    const float dx = float(t.a), dy = float(t.c);
    float rn = 0, rd = 0, rw = 0;
    for (int u = u0; u <= u1; ++u, x += dx, y += dy) {
      // Accumulated steps may drift a hair past the span's end.
      const float xc = std::clamp(x, 0.f, float(gi_.cols) - 1.001f);
      const float yc = std::clamp(y, 0.f, float(gi_.rows) - 1.001f);
      float wk = 1.f;
      if (weighted_) wk = std::min(wjr[u], Bilinear(li_->weight, xc, yc));
      const float gi = Bilinear(gi_, xc, yc), gj = gjr[u];
      rn += wk * std::abs(gi - gj);
      rd += wk * (gi + gj);
      rw += wk;
    }
    num += rn;
    den += rd;
    wsum += rw;
    samples += size_t(u1 - u0 + 1);
  }
  out.overlap_px2 = double(samples) / (s * s);
  out.weight_share = samples ? wsum / double(samples) : 0.0;
  if (out.overlap_px2 < min_overlap_px2_ || !(den > 0)) return out;
  // An overlap that is nearly all bee (weight ~0) says nothing.
  if (out.weight_share * out.overlap_px2 < 0.25 * min_overlap_px2_) return out;
  out.e_grad = num / den;
  return out;
}

}  // namespace combwatch
