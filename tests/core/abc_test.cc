#include "core/registration/abc.h"

#include <cmath>
#include <functional>
#include <random>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/imgproc.hpp>

#include "core/image/preprocess.h"
#include "core/registration/coarse_score.h"
#include "sim/sim.h"

namespace combwatch {
namespace {

// Inter-row views of the simulated comb: 480x270 at 40 um (cells of 135 px),
// frame j below frame i with 30 % overlap, a small rotation, frame j one
// second later with the lighting of the next row (gain and offset shift).
constexpr int kWidth = 480, kHeight = 270;
constexpr double kCellPx = 5.4 * 1000.0 / 40.0;

sim::SimOptions CombOptions(double coverage) {
  sim::SimOptions so = sim::SimOptions::Preset("small").value();
  so.gantry.width = kWidth;
  so.gantry.height = kHeight;
  so.bees.coverage = coverage;
  return so;
}

PreparedFrame Prepare(const cv::Mat& img) {
  PreprocessOptions o;
  o.levels = 3;
  auto r = PrepareFrame(img, cv::Mat(), o);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return std::move(r).value();
}

struct InterRowPair {
  PreparedFrame fi, fj;
  Affine2 truth;  // T_ij
};

InterRowPair MakePair(const sim::SimScan& scan, const Affine2& pose_j_offset = Affine2::Identity()) {
  const Affine2 pose_i = Affine2::Translation(200, 150);
  const double c = std::cos(0.002), s = std::sin(0.002);
  const Affine2 pose_j = pose_j_offset * Affine2{c, -s, 205, s, c, 150 + 0.7 * kHeight};
  // Frame 10 lies in row 1 of the small preset: another row's lighting.
  return {Prepare(scan.RenderView(pose_i, 0.0, 0)), Prepare(scan.RenderView(pose_j, 1.0, 10)),
          pose_i.Inverse() * pose_j};
}

Affine2 OdometryStart(const Affine2& truth, double error_cells, double direction_rad) {
  const double e = error_cells * kCellPx;
  return Affine2::Translation(truth.tx + e * std::cos(direction_rad), truth.ty + e * std::sin(direction_rad));
}

KltOptions InterRowKlt() {
  KltOptions o;
  o.levels = 3;
  o.robust_covariance = false;  // as the mapping job's inter-row edges
  o.max_predicted_error_px = 0.5;
  return o;
}

AbcOptions Colony(uint64_t seed = 1) {
  AbcOptions o;
  o.cell_px = kCellPx;
  o.seed = seed;
  return o;
}

TEST(Abc, OptionsValidateThemselves) {
  std::string why;
  AbcOptions o;
  EXPECT_FALSE(o.IsValid(&why)) << "no window and no cell pitch";
  EXPECT_NE(why.find("cell_px"), std::string::npos) << why;
  o.cell_px = 100;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.window_px = 300;
  o.cell_px = 0;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  for (auto bad : std::vector<std::function<void(AbcOptions&)>>{
           [](AbcOptions& a) { a.population = 1; },        [](AbcOptions& a) { a.cycles = -1; },
           [](AbcOptions& a) { a.abandon_limit = 0; },     [](AbcOptions& a) { a.window_px = -1; },
           [](AbcOptions& a) { a.cell_px = NAN; },          [](AbcOptions& a) { a.max_rotation_rad = 1; },
           [](AbcOptions& a) { a.score_level = -2; },      [](AbcOptions& a) { a.min_overlap_share = 1; },
           [](AbcOptions& a) { a.klt_starts = 0; },        [](AbcOptions& a) { a.agree_px = 0; },
           [](AbcOptions& a) { a.score_smooth_px = -1; }}) {
    AbcOptions b = Colony();
    bad(b);
    why.clear();
    EXPECT_FALSE(b.IsValid(&why));
    EXPECT_FALSE(why.empty());
  }
}

TEST(Abc, BadOptionsAndFramesAreErrorsNotCrashes) {
  const sim::SimScan scan(CombOptions(0.0));
  const InterRowPair p = MakePair(scan);
  const Affine2 start = OdometryStart(p.truth, 1.0, 0.3);
  AbcOptions bad = Colony();
  bad.population = 0;
  auto r = AbcRecover(p.fi, p.fj, start, bad, InterRowKlt());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("population"), std::string::npos) << r.error().message;

  KltOptions five = InterRowKlt();
  five.levels = 5;  // more than the frames were prepared with
  r = AbcRecover(p.fi, p.fj, start, Colony(), five);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("pyramid levels"), std::string::npos) << r.error().message;

  AbcOptions level = Colony();
  level.score_level = 4;
  EXPECT_FALSE(AbcRecover(p.fi, p.fj, start, level, InterRowKlt()).ok());
  EXPECT_FALSE(AbcRecover(p.fi, p.fj, Affine2{0, 0, 0, 0, 0, 0}, Colony(), InterRowKlt()).ok());
}

TEST(Abc, SameSeedSameSearch) {
  const sim::SimScan scan(CombOptions(0.3));
  const InterRowPair p = MakePair(scan);
  const Affine2 start = OdometryStart(p.truth, 1.5, 2.0);
  AbcOptions o = Colony(7);
  o.cycles = 10;
  const AbcResult a = AbcRecover(p.fi, p.fj, start, o, InterRowKlt()).value();
  const AbcResult b = AbcRecover(p.fi, p.fj, start, o, InterRowKlt()).value();
  EXPECT_EQ(a.evaluations, b.evaluations);
  EXPECT_EQ(a.best.ToArray(), b.best.ToArray());
  EXPECT_EQ(a.best_cost, b.best_cost);
  EXPECT_EQ(a.klt.T.ToArray(), b.klt.T.ToArray());
  EXPECT_EQ(a.klt.success, b.klt.success);
  // population initial sources + 2 trials per source and cycle + at most one scout per cycle.
  EXPECT_GE(a.evaluations, o.population * (1 + 2 * o.cycles));
  EXPECT_LE(a.evaluations, o.population * (1 + 2 * o.cycles) + o.cycles);
  // Another seed searches differently (the candidates drawn differ).
  o.seed = 8;
  const AbcResult c = AbcRecover(p.fi, p.fj, start, o, InterRowKlt()).value();
  EXPECT_NE(a.best.ToArray(), c.best.ToArray());
}

TEST(Abc, RecoversInterRowPairsOneToTwoCellsOffWhereTheKltFails) {
  const sim::SimScan scan(CombOptions(0.0));
  const InterRowPair p = MakePair(scan);
  // The plain KLT registers the pair from the true translation: the pair is
  // registrable, what follows is about the start.
  const KltResult near = RegisterPair(p.fi, p.fj, Affine2::Translation(p.truth.tx, p.truth.ty), InterRowKlt());
  ASSERT_TRUE(near.success) << near.failure;
  ASSERT_LT(MaxGridDisplacement(near.T, p.truth, kWidth, kHeight), 1.0);
  for (const auto& [cells, direction] : std::vector<std::pair<double, double>>{{1.0, 2.0}, {1.5, 4.0}, {2.0, 0.5}}) {
    const Affine2 start = OdometryStart(p.truth, cells, direction);
    const KltResult plain = RegisterPair(p.fi, p.fj, start, InterRowKlt());
    EXPECT_FALSE(plain.success && MaxGridDisplacement(plain.T, p.truth, kWidth, kHeight) < 1.0)
        << cells << " cells off: the plain KLT should be outside its basin";
    const AbcResult r = AbcRecover(p.fi, p.fj, start, Colony(), InterRowKlt()).value();
    EXPECT_TRUE(r.klt.success) << cells << " cells: " << r.klt.failure;
    EXPECT_LT(MaxGridDisplacement(r.klt.T, p.truth, kWidth, kHeight), 1.0) << cells << " cells";
    // The colony's own best is on the right cell already (coarse level: a few px).
    EXPECT_LT(MaxGridDisplacement(r.best, p.truth, kWidth, kHeight), 0.25 * kCellPx) << cells << " cells";
    EXPECT_FALSE(r.ambiguous);
    EXPECT_GE(r.klt_runs, 1);
  }
}

TEST(Abc, NoOverlapIsNotRecovered) {
  // Frame j shows comb from elsewhere (1100 px to the right, 300 px down):
  // the walls line up at some shift in the window, the contents never do.
  const sim::SimScan scan(CombOptions(0.0));
  const InterRowPair p = MakePair(scan, Affine2::Translation(1100, 300));
  const Affine2 odometry_says = Affine2::Translation(5, 0.7 * kHeight);
  const AbcResult r = AbcRecover(p.fi, p.fj, odometry_says, Colony(), InterRowKlt()).value();
  EXPECT_FALSE(r.klt.success) << "matched unrelated comb, e_grad " << r.klt.e_grad;
  EXPECT_FALSE(r.klt.failure.empty());
  EXPECT_GT(r.evaluations, 0);
}

// Dark bee bodies with bright tags over the whole image.
cv::Mat BeeCarpet(uint32_t seed) {
  cv::Mat img(kHeight, kWidth, CV_8U, cv::Scalar(120));
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(0, kWidth), uy(0, kHeight), ua(0, 180);
  for (int k = 0; k < 900; ++k) {
    const cv::Point2f c(float(ux(rng)), float(uy(rng)));
    cv::ellipse(img, cv::RotatedRect(c, cv::Size2f(60, 22), float(ua(rng))), cv::Scalar(25 + k % 40), -1);
    cv::circle(img, c, 5, cv::Scalar(220), -1);
  }
  cv::GaussianBlur(img, img, cv::Size(), 1.0);
  return img;
}

TEST(Abc, PureBeesAreNotRecovered) {
  // The bees moved between the rows: nothing in the overlap is comb.
  const PreparedFrame fi = Prepare(BeeCarpet(1)), fj = Prepare(BeeCarpet(2));
  const Affine2 start = Affine2::Translation(3, 0.7 * kHeight);
  const AbcResult r = AbcRecover(fi, fj, start, Colony(), InterRowKlt()).value();
  EXPECT_FALSE(r.klt.success) << "registered bees, e_grad " << r.klt.e_grad;
}

TEST(CoarseScore, RightTransformScoresBestAndSliversScoreWorst) {
  const sim::SimScan scan(CombOptions(0.0));
  const InterRowPair p = MakePair(scan);
  const CoarseGradientScorer scorer(p.fi, p.fj, 2, 0.05 * kWidth * kHeight, 2.0);
  std::string why;
  ASSERT_TRUE(scorer.Valid(&why)) << why;
  const CoarseScore right = scorer.Score(p.truth);
  EXPECT_LT(right.e_grad, 0.1);
  EXPECT_NEAR(right.overlap_px2, 0.3 * kWidth * kHeight, 0.05 * kWidth * kHeight);
  // Half a cell off scores clearly worse.
  const CoarseScore off = scorer.Score(Affine2::Translation(0.5 * kCellPx, 0) * p.truth);
  EXPECT_GT(off.e_grad, right.e_grad + 0.05);
  // A 10-px sliver of overlap (below 5 % of the frame) scores the worst.
  const CoarseScore sliver = scorer.Score(Affine2::Translation(p.truth.tx, kHeight - 10));
  EXPECT_EQ(sliver.e_grad, 1.0);
  EXPECT_GT(sliver.overlap_px2, 0.0);
  // A level the frames lack is reported, not read.
  const CoarseGradientScorer missing(p.fi, p.fj, 5, 0.0);
  EXPECT_FALSE(missing.Valid(&why));
  EXPECT_EQ(missing.Score(p.truth).e_grad, 1.0);
}

}  // namespace
}  // namespace combwatch
