// PrepareFrame's fused row passes against the same definitions written as
// whole-image OpenCV filters (the implementation before it was fused).
#include "core/image/preprocess.h"

#include <gtest/gtest.h>

#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

cv::Mat Texture(int w, int h, uint32_t seed) {
  cv::Mat noise(h, w, CV_32F), m;
  cv::RNG rng(seed);
  rng.fill(noise, cv::RNG::NORMAL, 0, 1);
  cv::GaussianBlur(noise, noise, cv::Size(0, 0), 2.0);
  // A lighting ramp: the local contrast normalisation must take it out.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) noise.at<float>(y, x) = 110 + 300 * noise.at<float>(y, x) + 0.2f * float(x);
  noise.convertTo(m, CV_8U);
  return m;
}

// The local-contrast level 0 as whole-image filters: 4x4 block means
// (INTER_AREA), the Gaussian at a quarter resolution, bilinear upsampling;
// the scale 1 / (6 sqrt(var + 1e-4)) on the small plane; then sigma-1
// smoothing and Sobel / 8, both with replicated borders.
struct Reference {
  cv::Mat raw, image, gx, gy, mag;
};
Reference Filters(const cv::Mat& u8, double sigma) {
  Reference r;
  cv::Mat f, small, blurred, mean, c, var_small, scale_small, scale;
  u8.convertTo(f, CV_32F, 1.0 / 255);
  const cv::Size quarter(u8.cols / 4, u8.rows / 4);
  cv::resize(f, small, quarter, 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(small, blurred, cv::Size(0, 0), sigma / 4, sigma / 4, cv::BORDER_REFLECT);
  cv::resize(blurred, mean, f.size(), 0, 0, cv::INTER_LINEAR);
  c = f - mean;
  cv::resize(c.mul(c), small, quarter, 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(small, var_small, cv::Size(0, 0), sigma / 4, sigma / 4, cv::BORDER_REFLECT);
  cv::sqrt(var_small + 1e-4, scale_small);
  scale_small = 1.0 / (6.0 * scale_small);
  cv::resize(scale_small, scale, f.size(), 0, 0, cv::INTER_LINEAR);
  r.raw = c.mul(scale) + 0.5;
  cv::GaussianBlur(r.raw, r.image, cv::Size(0, 0), 1.0, 1.0, cv::BORDER_REPLICATE);
  cv::Sobel(r.image, r.gx, CV_32F, 1, 0, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
  cv::Sobel(r.image, r.gy, CV_32F, 0, 1, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
  cv::magnitude(r.gx, r.gy, r.mag);
  return r;
}

double MaxDiff(const cv::Mat& a, const cv::Mat& b) { return cv::norm(a, b, cv::NORM_INF); }

TEST(Preprocess, FusedPassesEqualTheFilters) {
  for (auto [w, h] : {std::pair{320, 180}, std::pair{64, 48}, std::pair{1920, 1080}}) {
    const cv::Mat u8 = Texture(w, h, uint32_t(w));
    PreprocessOptions o;
    o.levels = 3;
    auto p = PrepareFrame(u8, cv::Mat(), o);
    ASSERT_TRUE(p.ok()) << p.error().message;
    const Reference r = Filters(u8, o.local_sigma_px);
    // Float sums in another order: 1e-5 of the [0, 1] range.
    EXPECT_LT(MaxDiff(p->levels[0].image, r.image), 1e-5) << w << "x" << h;
    EXPECT_LT(MaxDiff(p->levels[0].gx, r.gx), 1e-5) << w << "x" << h;
    EXPECT_LT(MaxDiff(p->levels[0].gy, r.gy), 1e-5) << w << "x" << h;
    EXPECT_LT(MaxDiff(p->grad_mag, r.mag), 1e-5) << w << "x" << h;
    // Level l + 1: pyrDown of level l's unsmoothed image, then the same.
    cv::Mat down = r.raw;
    for (int l = 1; l < 3; ++l) {
      cv::Mat next, image, gx;
      cv::pyrDown(down, next);
      down = next;
      cv::GaussianBlur(down, image, cv::Size(0, 0), 1.0, 1.0, cv::BORDER_REPLICATE);
      cv::Sobel(image, gx, CV_32F, 1, 0, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
      EXPECT_LT(MaxDiff(p->levels[size_t(l)].image, image), 1e-5) << w << "x" << h << " level " << l;
      EXPECT_LT(MaxDiff(p->levels[size_t(l)].gx, gx), 1e-5) << w << "x" << h << " level " << l;
    }
  }
}

TEST(Preprocess, SixteenBitAndOddSizesAgree) {
  // A 16-bit frame of the same scene (x 257) prepares to the same numbers.
  const cv::Mat u8 = Texture(322, 181, 5);  // not a multiple of 4: partial blocks
  cv::Mat u16;
  u8.convertTo(u16, CV_16U, 257.0);
  PreprocessOptions o;
  auto a = PrepareFrame(u8, cv::Mat(), o);
  auto b = PrepareFrame(u16, cv::Mat(), o);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_LT(MaxDiff(a->levels[0].image, b->levels[0].image), 1e-5);
  EXPECT_LT(MaxDiff(a->grad_mag, b->grad_mag), 1e-5);
  EXPECT_EQ(a->levels[1].image.size(), cv::Size(161, 91));
  EXPECT_TRUE(cv::checkRange(a->levels[0].image) && cv::checkRange(a->grad_mag));
  // The ramp is gone: left and right halves have the same mean level.
  const cv::Mat& img = a->levels[0].image;
  const double left = cv::mean(img(cv::Rect(0, 0, 161, 181)))[0];
  const double right = cv::mean(img(cv::Rect(161, 0, 161, 181)))[0];
  EXPECT_NEAR(left, right, 0.02);
}

TEST(Preprocess, OtherContrastMethodsAndSmoothing) {
  const cv::Mat u8 = Texture(200, 120, 9);
  for (ContrastMethod m : {ContrastMethod::kNone, ContrastMethod::kClahe})
    for (double smooth : {0.0, 1.0, 2.5}) {
      PreprocessOptions o;
      o.contrast = m;
      o.smooth_sigma_px = smooth;
      auto p = PrepareFrame(u8, cv::Mat(), o);
      ASSERT_TRUE(p.ok());
      cv::Mat raw, image, gx;
      if (m == ContrastMethod::kNone) {
        u8.convertTo(raw, CV_32F, 1.0 / 255);
      } else {
        cv::Mat eq;
        cv::createCLAHE(o.clahe_clip_limit, cv::Size(o.clahe_tile_grid, o.clahe_tile_grid))->apply(u8, eq);
        eq.convertTo(raw, CV_32F, 1.0 / 255);
      }
      if (smooth > 0) cv::GaussianBlur(raw, image, cv::Size(0, 0), smooth, smooth, cv::BORDER_REPLICATE);
      else image = raw;
      cv::Sobel(image, gx, CV_32F, 1, 0, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
      EXPECT_LT(MaxDiff(p->levels[0].image, image), 1e-5) << ContrastMethodName(m) << " smooth " << smooth;
      EXPECT_LT(MaxDiff(p->levels[0].gx, gx), 1e-5) << ContrastMethodName(m) << " smooth " << smooth;
    }
}

}  // namespace
}  // namespace combwatch
