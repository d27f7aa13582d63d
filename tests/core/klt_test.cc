#include "core/registration/klt.h"

#include <random>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "sim/fixtures/static_camera_tiles.h"
#include "core/image/preprocess.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {

// A comb-like texture: bright hexagonal walls around dark cells whose depth
// varies from cell to cell, over smooth shading, evaluated analytically so any
// affine view of it is exact (no resampling).
double World(double x, double y, uint32_t seed) {
  const double cell = 40.0;  // across flats
  // Pointy-top hexagonal lattice: basis a1 = (cell, 0), a2 = (cell / 2, cell * sqrt(3) / 2).
  const double r3 = std::sqrt(3.0);
  const double fq = (x - y / r3) / cell, fr = (2 * y / r3) / cell;
  double best = 1e9;
  int bq = 0, br = 0;
  for (int dq = -1; dq <= 2; ++dq)
    for (int dr = -1; dr <= 2; ++dr) {
      const int q = int(std::floor(fq)) + dq, r = int(std::floor(fr)) + dr;
      const double cx = cell * (q + 0.5 * r), cy = cell * r3 / 2 * r;
      const double d = std::hypot(x - cx, y - cy);
      if (d < best) { best = d; bq = q; br = r; }
    }
  const double cx = cell * (bq + 0.5 * br), cy = cell * r3 / 2 * br;
  double edge = 0;  // distance from the centre along the three flat normals
  for (int k = 0; k < 3; ++k) {
    const double a = M_PI / 6 + k * M_PI / 3;
    edge = std::max(edge, std::abs((x - cx) * std::cos(a) + (y - cy) * std::sin(a)));
  }
  const double to_wall = cell / 2 - edge;  // 0 on the wall centre line
  const double wall = std::exp(-to_wall * to_wall / (2 * 1.5 * 1.5));
  // Hashed in uint32_t: the same bits as before, without signed overflow (UBSan).
  const uint32_t h = (uint32_t(bq) * 73856093u) ^ (uint32_t(br) * 19349663u) ^ (seed * 83492791u);
  const double depth = 0.15 + 0.2 * double(h % 1000) / 1000.0;
  const double shade = 0.08 * std::sin(0.013 * x + seed) * std::cos(0.017 * y + 2 * seed);
  return depth + 0.5 * wall + shade + 0.1;
}

cv::Mat Render(const Affine2& pose, int w, int h, uint32_t seed, int depth = CV_8U) {
  cv::Mat f(h, w, CV_32F);
  for (int v = 0; v < h; ++v)
    for (int u = 0; u < w; ++u) {
      double x, y;
      pose.Apply(u, v, &x, &y);
      f.at<float>(v, u) = float(World(x, y, seed));
    }
  cv::Mat out;
  f.convertTo(out, depth, depth == CV_8U ? 255.0 : 65535.0);
  return out;
}

// Dark elongated blobs at random places covering about `share` of the image.
void PaintBees(cv::Mat& img, double share, uint32_t seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, img.cols), uy(0, img.rows), ua(0, 180);
  cv::Mat mask(img.size(), CV_8U, cv::Scalar(0));
  while (cv::countNonZero(mask) < share * img.total()) {
    const cv::Point2f c(float(ux(rng)), float(uy(rng)));
    cv::ellipse(mask, cv::RotatedRect(c, cv::Size2f(36, 14), float(ua(rng))), cv::Scalar(255), -1);
    cv::ellipse(img, cv::RotatedRect(c, cv::Size2f(36, 14), float(ua(rng))), cv::Scalar(30), -1);
    cv::circle(img, c, 4, cv::Scalar(230), -1);  // a bright tag
  }
}

PreparedFrame Prepare(const cv::Mat& img, int levels = 3) {
  PreprocessOptions o;
  o.levels = levels;
  auto r = PrepareFrame(img, cv::Mat(), o);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return std::move(r).value();
}

TEST(Klt, RecoversKnownAffineFromOffsetStart) {
  const int w = 480, h = 270;
  const Affine2 pose_i = Affine2::Translation(100, 50);
  // Frame j: 120 px further along the row, rotated 3 mrad, scaled 0.2 %, sheared.
  const Affine2 pose_j{1.002 * std::cos(0.003), -std::sin(0.003) + 0.001, 220, std::sin(0.003), 0.999 * std::cos(0.003), 53};
  const Affine2 truth = pose_i.Inverse() * pose_j;
  const PreparedFrame fi = Prepare(Render(pose_i, w, h, 1));
  const PreparedFrame fj = Prepare(Render(pose_j, w, h, 1));
  for (int levels : {1, 3}) {
    KltOptions o;
    o.levels = levels;
    const Affine2 start = Affine2::Translation(truth.tx + 3.0, truth.ty - 2.0);
    const KltResult r = RegisterPair(fi, fj, start, o);
    EXPECT_TRUE(r.success) << "levels " << levels << ": " << r.failure;
    EXPECT_EQ(r.model, KltModel::kAffine) << "a determined affine fit is the measurement";
    EXPECT_LT(MaxGridDisplacement(r.T, truth, w, h), 0.05) << "levels " << levels;
    EXPECT_LT(r.e_grad, 0.1);
    EXPECT_LT(r.iterations, o.max_iterations);
  }
}

TEST(Klt, SixteenBitAndEightBitAgree) {
  const int w = 400, h = 240;
  const Affine2 pose_i = Affine2::Translation(0, 0), pose_j = Affine2::Translation(90.4, 3.7);
  const Affine2 truth = pose_i.Inverse() * pose_j;
  const Affine2 start = Affine2::Translation(93, 2);
  KltOptions o;
  const KltResult r8 = RegisterPair(Prepare(Render(pose_i, w, h, 2)), Prepare(Render(pose_j, w, h, 2)), start, o);
  const KltResult r16 = RegisterPair(Prepare(Render(pose_i, w, h, 2, CV_16U)),
                                     Prepare(Render(pose_j, w, h, 2, CV_16U)), start, o);
  ASSERT_TRUE(r8.success && r16.success);
  EXPECT_LT(MaxGridDisplacement(r8.T, truth, w, h), 0.05);
  EXPECT_LT(MaxGridDisplacement(r16.T, truth, w, h), 0.05);
  // E_grad is normalised by bit depth and gradient energy: same scene, same number.
  EXPECT_NEAR(r8.e_grad, r16.e_grad, 0.02);
}

TEST(Klt, RobustWeightsIgnoreMovingBees) {
  const int w = 480, h = 270;
  const Affine2 pose_i = Affine2::Translation(0, 0), pose_j = Affine2::Translation(130, -4);
  const Affine2 truth = pose_i.Inverse() * pose_j;
  cv::Mat ii = Render(pose_i, w, h, 3), ij = Render(pose_j, w, h, 3);
  PaintBees(ii, 0.25, 10);  // different bees in each frame: they moved (44% of the overlap)
  PaintBees(ij, 0.25, 11);
  const PreparedFrame fi = Prepare(ii), fj = Prepare(ij);
  const Affine2 start = Affine2::Translation(truth.tx - 4, truth.ty + 3);
  KltOptions robust;
  const KltResult r = RegisterPair(fi, fj, start, robust);
  EXPECT_TRUE(r.success) << r.failure;
  const double robust_error = MaxGridDisplacement(r.T, truth, w, h);
  EXPECT_LT(robust_error, 0.15);
  KltOptions plain;
  plain.robust = false;
  const KltResult p = RegisterPair(fi, fj, start, plain);
  // Least squares is pulled by the bees; the robust estimate is not.
  EXPECT_GT(MaxGridDisplacement(p.T, truth, w, h), robust_error);
}

TEST(Klt, UnrelatedImagesAreNotASuccess) {
  const int w = 400, h = 240;
  const PreparedFrame fi = Prepare(Render(Affine2::Translation(0, 0), w, h, 4));
  // Another comb altogether (other shading seed, rotated lattice).
  const Affine2 other{std::cos(0.4), -std::sin(0.4), 5000, std::sin(0.4), std::cos(0.4), 7000};
  const PreparedFrame fj = Prepare(Render(other, w, h, 9));
  const KltResult r = RegisterPair(fi, fj, Affine2::Translation(100, 0), KltOptions{});
  EXPECT_FALSE(r.success);
  EXPECT_FALSE(r.failure.empty());
  EXPECT_GT(GradientError(fi, fj, Affine2::Translation(100, 0)), 0.3);
}

TEST(Klt, TooSmallOverlapFailsCleanly) {
  const int w = 320, h = 200;
  const PreparedFrame fi = Prepare(Render(Affine2::Translation(0, 0), w, h, 5));
  const PreparedFrame fj = Prepare(Render(Affine2::Translation(318, 0), w, h, 5));
  const KltResult r = RegisterPair(fi, fj, Affine2::Translation(318, 0), KltOptions{});
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("overlap"), std::string::npos);
}

TEST(Klt, OptionsValidateThemselves) {
  std::string why;
  KltOptions o;
  EXPECT_TRUE(o.IsValid(&why));
  o.levels = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("levels"), std::string::npos);
  o = KltOptions{};
  o.min_inlier_share = 1.5;
  EXPECT_FALSE(o.IsValid(&why));
  const PreparedFrame f = Prepare(Render(Affine2::Translation(0, 0), 200, 120, 6));
  const KltResult r = RegisterPair(f, f, Affine2::Identity(), o);
  EXPECT_FALSE(r.success);
  EXPECT_NE(r.failure.find("invalid options"), std::string::npos);
}

TEST(Preprocess, RejectsBadInput) {
  PreprocessOptions o;
  EXPECT_FALSE(PrepareFrame(cv::Mat(), cv::Mat(), o).ok());
  EXPECT_FALSE(PrepareFrame(cv::Mat(100, 100, CV_8UC3), cv::Mat(), o).ok());
  EXPECT_FALSE(PrepareFrame(cv::Mat(10, 10, CV_8UC1, cv::Scalar(0)), cv::Mat(), o).ok());  // too small for 3 levels
  EXPECT_FALSE(PrepareFrame(cv::Mat(100, 100, CV_8UC1), cv::Mat(50, 50, CV_32F), o).ok());
  auto ok = PrepareFrame(cv::Mat(100, 120, CV_8UC1, cv::Scalar(7)), cv::Mat(), o);
  ASSERT_TRUE(ok.ok());
  EXPECT_EQ(ok->levels.size(), 3u);
  EXPECT_EQ(ok->levels[2].image.cols, 30);
}
// An overlap strip 50 px wide, and noise: the translation is determined
// there, the affine part is not (at the far side of the frame it swings
// freely). Translation first measures the translation and says so; the
// affine-only fit is declined as poorly determined.
TEST(Klt, TranslationStandsWhereTheAffineIsNotDetermined) {
  const int w = 480, h = 270;
  const Affine2 pose_i = Affine2::Translation(0, 0), pose_j = Affine2::Translation(430, 3);
  const Affine2 truth = pose_i.Inverse() * pose_j;
  cv::Mat ii = Render(pose_i, w, h, 6), ij = Render(pose_j, w, h, 6);
  cv::RNG rng(5);
  for (cv::Mat* m : {&ii, &ij}) {
    cv::Mat noise(m->size(), CV_16S), sum;
    rng.fill(noise, cv::RNG::NORMAL, 0, 6);
    cv::add(*m, noise, sum, cv::noArray(), CV_16S);
    sum.convertTo(*m, CV_8U);
  }
  const PreparedFrame fi = Prepare(ii, 1), fj = Prepare(ij, 1);
  const Affine2 start = Affine2::Translation(truth.tx + 2, truth.ty - 1.5);
  KltOptions o;
  o.levels = 1;
  const KltResult r = RegisterPair(fi, fj, start, o);
  EXPECT_EQ(r.model, KltModel::kTranslation);
  EXPECT_DOUBLE_EQ(r.T.a, 1.0);
  EXPECT_DOUBLE_EQ(r.T.b, 0.0);
  EXPECT_LT(MaxGridDisplacement(r.T, truth, w, h), 0.2);
  EXPECT_TRUE(r.success) << r.failure;
  o.translation_first = false;
  const KltResult a = RegisterPair(fi, fj, start, o);
  EXPECT_FALSE(a.success);
  EXPECT_GT(a.predicted_error_px, o.max_predicted_error_px);
}

// Real comb, real bees: windows of the static BeesBook frames, each window of a
// pair from a different moment. Per pair (no row consistency), from an
// odometry-like start 10 px off.
TEST(KltBeesbook, ModerateHivePairsAreRight) {
  const auto dir = testing::BeesbookDir();
  if (!dir) GTEST_SKIP() << "../shared/data/beesbook absent";
  auto frames = bench::LoadBeesbookFrames(*dir, "c0_2016_");
  ASSERT_TRUE(frames.ok()) << frames.error().message;
  bench::TilePairOptions po;
  const auto pairs = bench::MakeTilePairs(*frames, 30, po);
  int right = 0, wrong_success = 0;
  for (const auto& p : pairs) {
    const KltResult r = RegisterPair(Prepare(p.tile_i, 1), Prepare(p.tile_j, 1), p.init, KltOptions{});
    const double e = MaxGridDisplacement(r.T, p.truth, po.width, po.height);
    right += e < 1.0;
    wrong_success += r.success && e >= 1.0;
  }
  // The KLT alone; the row's triangle check (diagnostics) removes the rest.
  EXPECT_GE(right, 28) << "of " << pairs.size();
  EXPECT_LE(wrong_success, 2);
}

// The 2015 bee carpet: the bees pull a free affine fit off while the
// translation holds (200 pairs from 5 px off: 126 right against 27).
TEST(KltBeesbook, CarpetTranslationHolds) {
  const auto dir = testing::BeesbookDir();
  if (!dir) GTEST_SKIP() << "../shared/data/beesbook absent";
  auto frames = bench::LoadBeesbookFrames(*dir, "c0_2015_");
  ASSERT_TRUE(frames.ok()) << frames.error().message;
  bench::TilePairOptions po;
  po.init_error_px = 5;
  const auto pairs = bench::MakeTilePairs(*frames, 40, po);
  int right_first = 0, right_affine = 0, translation = 0;
  for (const auto& p : pairs) {
    const PreparedFrame fi = Prepare(p.tile_i, 1), fj = Prepare(p.tile_j, 1);
    KltOptions o;
    const KltResult r = RegisterPair(fi, fj, p.init, o);
    right_first += MaxGridDisplacement(r.T, p.truth, po.width, po.height) < 1.0;
    translation += r.model == KltModel::kTranslation;
    o.translation_first = false;
    const KltResult a = RegisterPair(fi, fj, p.init, o);
    right_affine += MaxGridDisplacement(a.T, p.truth, po.width, po.height) < 1.0;
  }
  EXPECT_GE(right_first, 20) << "of " << pairs.size();
  EXPECT_GE(right_first, 2 * right_affine + 8);
  EXPECT_GE(translation, 30) << "under a carpet the affine part is rarely determined";
}

}  // namespace
}  // namespace combwatch
