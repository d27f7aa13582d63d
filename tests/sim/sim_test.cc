// Tests of the simulator: presets and validation, determinism, serpentine
// geometry, rendering consistent with the true poses (and smooth in the pose),
// bees and heatmaps, odometry error models, and the written scan.
#include "sim/sim.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <functional>
#include <map>
#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>
#include <sstream>

#include "core/scan/scan.h"
#include "tests/tests_common.h"

namespace combwatch::sim {
namespace {

namespace fs = std::filesystem;

SimOptions Small() { return SimOptions::Preset("small").value(); }

// Lighting that is the same for every frame and pixel, and no sensor noise:
// frames then differ only by pose and bees.
SimOptions FlatLight(SimOptions o) {
  o.lighting.row_gain_sigma = 0;
  o.lighting.row_offset_sigma = 0;
  o.lighting.gradient = 0;
  o.lighting.vignetting = 0;
  o.lighting.noise_sigma = 0;
  o.lighting.frame_gain_sigma = 0;
  return o;
}

SimOptions NoBees(SimOptions o) {
  o.bees.coverage = 0;
  return o;
}

SimOptions NoOdometryError(SimOptions o) {
  o.odometry = OdometryErrorOptions{};
  o.odometry.scale_error_x = 0;
  o.odometry.scale_error_y = 0;
  o.odometry.backlash_mm = 0;
  o.odometry.row_drift_mm = 0;
  o.odometry.noise_mm = 0;
  o.odometry.jump_probability = 0;
  o.odometry.clock_offset_ms = 0;
  o.odometry.squareness_rad = 0;
  return o;
}

// Linear interpolation of the reports at t, as SCAN_FORMAT.md defines it.
std::array<double, 2> Interpolate(const std::vector<PositionSample>& p, int64_t t) {
  auto it = std::lower_bound(p.begin(), p.end(), t,
                             [](const PositionSample& s, int64_t v) { return s.timestamp_ns < v; });
  if (it == p.begin()) return {it->x_mm, it->y_mm};
  if (it == p.end()) return {p.back().x_mm, p.back().y_mm};
  const auto& a = *(it - 1);
  const auto& b = *it;
  const double f = static_cast<double>(t - a.timestamp_ns) / static_cast<double>(b.timestamp_ns - a.timestamp_ns);
  return {a.x_mm + f * (b.x_mm - a.x_mm), a.y_mm + f * (b.y_mm - a.y_mm)};
}

// Reported minus true position of every frame, mm.
std::vector<std::array<double, 2>> OdometryErrors(const SimScan& sim) {
  std::vector<std::array<double, 2>> e;
  for (size_t k = 0; k < sim.frame_count(); ++k) {
    const auto r = Interpolate(sim.positions(), sim.frame_timestamp_ns(k));
    const auto t = sim.true_position_mm(k);
    e.push_back({r[0] - t[0], r[1] - t[1]});
  }
  return e;
}

double RowDirection(const SimScan& sim, size_t k) { return sim.row_of(k) % 2 == 0 ? 1.0 : -1.0; }

// Frame j resampled into frame i's pixels with the true relative transform
// T_ij = T_i^-1 T_j; `valid` marks pixels that frame j covers.
cv::Mat WarpInto(const SimScan& sim, size_t i, size_t j, const cv::Mat& image_j, cv::Mat* valid, int interp = cv::INTER_LINEAR) {
  const Affine2 t = sim.true_pose(i).Inverse() * sim.true_pose(j);
  const cv::Mat m = (cv::Mat_<double>(2, 3) << t.a, t.b, t.tx, t.c, t.d, t.ty);
  cv::Mat out;
  cv::warpAffine(image_j, out, m, image_j.size(), interp, cv::BORDER_CONSTANT, 0);
  if (valid) {
    cv::Mat ones(image_j.size(), CV_8UC1, cv::Scalar(255));
    cv::warpAffine(ones, *valid, m, image_j.size(), cv::INTER_NEAREST, cv::BORDER_CONSTANT, 0);
    cv::erode(*valid, *valid, cv::Mat(), cv::Point(-1, -1), 3);
  }
  return out;
}

double MeanAbsDiff(const cv::Mat& a, const cv::Mat& b, const cv::Mat& mask) {
  cv::Mat d;
  cv::absdiff(a, b, d);
  return cv::mean(d, mask)[0];
}

// ---------------------------------------------------------------- options

TEST(SimOptions, PresetsAreValidAndSized) {
  std::string error;
  const SimOptions small = Small();
  EXPECT_TRUE(small.IsValid(&error)) << error;
  EXPECT_EQ(small.gantry.rows, 3);
  EXPECT_EQ(small.gantry.cols, 8);
  EXPECT_EQ(small.gantry.width, 640);
  EXPECT_EQ(small.gantry.height, 360);
  EXPECT_DOUBLE_EQ(small.gantry.pixel_size_um, 40.0);

  const auto dense = SimOptions::Preset("dense");
  ASSERT_TRUE(dense.ok());
  EXPECT_TRUE(dense->IsValid(&error)) << error;
  EXPECT_GE(dense->bees.coverage, 1.0);
  EXPECT_EQ(dense->gantry.rows * dense->gantry.cols, 24);

  const auto hive = SimOptions::Preset("hive");
  ASSERT_TRUE(hive.ok());
  EXPECT_TRUE(hive->IsValid(&error)) << error;
  EXPECT_EQ(hive->gantry.width, 1920);
  EXPECT_EQ(hive->gantry.height, 1080);
  EXPECT_EQ(hive->gantry.rows * hive->gantry.cols, 9000);
}

TEST(SimOptions, UnknownPresetIsAnError) {
  const auto r = SimOptions::Preset("huge");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("huge"), std::string::npos);
}

TEST(SimOptions, IsValidNamesTheField) {
  struct Case {
    std::function<void(SimOptions*)> mutate;
    std::string field;
  };
  const std::vector<Case> cases = {
      {[](SimOptions* o) { o->gantry.overlap_x = 1.0; }, "gantry.overlap_x"},
      {[](SimOptions* o) { o->gantry.overlap_y = 0.0; }, "gantry.overlap_y"},
      {[](SimOptions* o) { o->gantry.rows = 0; }, "gantry.rows"},
      {[](SimOptions* o) { o->gantry.cols = -3; }, "gantry.cols"},
      {[](SimOptions* o) { o->gantry.width = 0; }, "gantry.width"},
      {[](SimOptions* o) { o->gantry.pixel_size_um = -40; }, "gantry.pixel_size_um"},
      {[](SimOptions* o) { o->gantry.frame_interval_s = 0; }, "gantry.frame_interval_s"},
      {[](SimOptions* o) { o->gantry.report_rate_hz = 0; }, "gantry.report_rate_hz"},
      {[](SimOptions* o) { o->bees.coverage = -0.1; }, "bees.coverage"},
      {[](SimOptions* o) { o->bees.still_fraction = 2; }, "bees.still_fraction"},
      {[](SimOptions* o) { o->bees.body_length_mm = std::nan(""); }, "bees.body_length_mm"},
      {[](SimOptions* o) { o->comb.wall_mm = 3.0; }, "comb.wall_mm"},
      {[](SimOptions* o) { o->comb.honey_fraction = 0.9; }, "comb.capped_fraction + comb.honey_fraction"},
      {[](SimOptions* o) { o->comb.margin_mm = -100; }, "comb.margin_mm"},
      {[](SimOptions* o) { o->lighting.noise_sigma = -1; }, "lighting.noise_sigma"},
      {[](SimOptions* o) { o->odometry.jump_probability = 1.5; }, "odometry.jump_probability"},
      {[](SimOptions* o) { o->odometry.backlash_mm = -0.1; }, "odometry.backlash_mm"},
      {[](SimOptions* o) { o->affine.scale_sigma = -1; }, "affine.scale_sigma"},
      {[](SimOptions* o) { o->scan_id.clear(); }, "scan_id"},
  };
  for (const auto& c : cases) {
    SimOptions o = Small();
    c.mutate(&o);
    std::string error;
    EXPECT_FALSE(o.IsValid(&error)) << c.field;
    EXPECT_NE(error.find(c.field), std::string::npos) << "message '" << error << "' should name " << c.field;
  }
  // A null error pointer is allowed.
  SimOptions bad = Small();
  bad.gantry.rows = 0;
  EXPECT_FALSE(bad.IsValid(nullptr));
}

// ---------------------------------------------------------------- determinism

TEST(SimScan, SameSeedSameFrames) {
  const SimOptions o = Small();
  const SimScan a(o), b(o);
  ASSERT_EQ(a.frame_count(), 24u);
  for (size_t k : {0u, 9u, 23u}) {
    cv::Mat ha, hb;
    const cv::Mat fa = a.RenderFrame(k, &ha), fb = b.RenderFrame(k, &hb);
    ASSERT_EQ(fa.type(), CV_8UC1);
    ASSERT_EQ(fa.size(), cv::Size(640, 360));
    EXPECT_EQ(cv::norm(fa, fb, cv::NORM_INF), 0) << k;
    EXPECT_EQ(cv::norm(ha, hb, cv::NORM_INF), 0) << k;
    // Rendering the same frame again (cached buffers reused) gives the same.
    EXPECT_EQ(cv::norm(fa, a.RenderFrame(k), cv::NORM_INF), 0) << k;
  }
  EXPECT_EQ(a.positions().size(), b.positions().size());
  for (size_t i = 0; i < a.positions().size(); i += 37) {
    EXPECT_EQ(a.positions()[i].x_mm, b.positions()[i].x_mm);
  }

  SimOptions other = o;
  other.seed = 2;
  const SimScan c(other);
  EXPECT_GT(cv::norm(a.RenderFrame(3), c.RenderFrame(3), cv::NORM_L1), 1e5);
}

// ---------------------------------------------------------------- geometry

TEST(SimScan, SerpentineGeometry) {
  const SimOptions o = Small();
  const SimScan sim(o);
  const double step_x_mm = o.gantry.width * (1 - o.gantry.overlap_x) * o.gantry.pixel_size_um / 1000;
  const double step_y_mm = o.gantry.height * (1 - o.gantry.overlap_y) * o.gantry.pixel_size_um / 1000;
  const double mm_to_px = 1000 / o.gantry.pixel_size_um;
  const ScanMeta meta = sim.meta();
  EXPECT_EQ(meta.mm_to_px[0], mm_to_px);
  EXPECT_EQ(meta.mm_to_px[3], mm_to_px);
  EXPECT_EQ(meta.mm_to_px[1], 0);
  EXPECT_EQ(meta.width, 640);
  EXPECT_EQ(sim.true_position_mm(0)[0], 0);
  EXPECT_EQ(sim.true_position_mm(0)[1], 0);
  for (size_t k = 0; k < sim.frame_count(); ++k) {
    const int row = static_cast<int>(k) / o.gantry.cols, j = static_cast<int>(k) % o.gantry.cols;
    EXPECT_EQ(sim.row_of(k), row);
    EXPECT_EQ(sim.col_of(k), row % 2 == 0 ? j : o.gantry.cols - 1 - j);
    EXPECT_NEAR(sim.true_position_mm(k)[1], row * step_y_mm, 1e-12);
    EXPECT_NEAR(sim.true_position_mm(k)[0], sim.col_of(k) * step_x_mm, 1e-12);
    // The true pose is close to the nominal translation (a small camera affine).
    const Affine2 p = sim.true_pose(k);
    EXPECT_NEAR(p.tx, mm_to_px * sim.true_position_mm(k)[0], 3.0);
    EXPECT_NEAR(p.ty, mm_to_px * sim.true_position_mm(k)[1], 3.0);
    EXPECT_LT(p.AffineDeviation(), 0.01);
    if (k + 1 < sim.frame_count() && sim.row_of(k + 1) == row) {
      // Consecutive frames of a row are one step apart, in the row's direction.
      const double dir = RowDirection(sim, k);
      EXPECT_NEAR(sim.true_position_mm(k + 1)[0] - sim.true_position_mm(k)[0], dir * step_x_mm, 1e-12);
      const Affine2 rel = sim.true_pose(k).Inverse() * sim.true_pose(k + 1);
      // Up to ~1 px from the camera rotation and its per-frame wobble.
      EXPECT_NEAR(rel.tx, dir * step_x_mm * mm_to_px, 1.0);
      EXPECT_NEAR(rel.ty, 0, 1.0);
      EXPECT_NEAR(sim.frame_time_s(k + 1) - sim.frame_time_s(k), o.gantry.frame_interval_s, 1e-12);
    } else if (k + 1 < sim.frame_count()) {
      // The row change keeps the column and takes row_change_s.
      EXPECT_EQ(sim.col_of(k + 1), sim.col_of(k));
      EXPECT_NEAR(sim.frame_time_s(k + 1) - sim.frame_time_s(k), o.gantry.row_change_s, 1e-12);
    }
    EXPECT_EQ(sim.frame_timestamp_ns(k),
              o.gantry.start_time_ns + std::llround(sim.frame_time_s(k) * 1e9) +
                  std::llround(o.odometry.clock_offset_ms * 1e6));
  }
}

TEST(SimScan, TrueAffineHasTheConfiguredRotation) {
  SimOptions o = Small();
  o.gantry.rows = 10;
  o.gantry.cols = 20;
  const SimScan sim(o);
  double sum = 0, sum_scale = 0;
  for (size_t k = 0; k < sim.frame_count(); ++k) {
    const AffineParts parts = Decompose(sim.true_pose(k));
    EXPECT_NEAR(parts.rotation_rad, o.affine.rotation_rad, 6 * o.affine.rotation_sigma_rad);
    EXPECT_NEAR(parts.ScaleDeviation(), 0, 6 * o.affine.scale_sigma);
    EXPECT_NEAR(parts.shear, 0, 6 * o.affine.shear_sigma + 1e-6);
    sum += parts.rotation_rad;
    sum_scale += parts.ScaleDeviation();
  }
  const double n = static_cast<double>(sim.frame_count());
  EXPECT_NEAR(sum / n, o.affine.rotation_rad, 4 * o.affine.rotation_sigma_rad / std::sqrt(n));
  EXPECT_NEAR(sum_scale / n, 0, 4 * o.affine.scale_sigma / std::sqrt(n));
  // The pair affine deviation is the per-frame noise only: the mount rotation cancels.
  const Affine2 rel = sim.true_pose(0).Inverse() * sim.true_pose(1);
  EXPECT_LT(rel.AffineDeviation(), 10 * o.affine.rotation_sigma_rad);
  EXPECT_GT(rel.AffineDeviation(), 0);
}

// ---------------------------------------------------------------- rendering

TEST(SimScan, FramesAgreeWithTheTruePoses) {
  const SimScan sim(FlatLight(NoBees(Small())));
  // Within a row (75% overlap) and across a row change (20% overlap).
  const std::vector<std::pair<size_t, size_t>> pairs = {{2, 3}, {3, 4}, {10, 11}, {7, 8}, {15, 16}, {0, 15}};
  for (const auto& [i, j] : pairs) {
    const cv::Mat fi = sim.RenderFrame(i), fj = sim.RenderFrame(j);
    cv::Mat valid;
    const cv::Mat warped = WarpInto(sim, i, j, fj, &valid);
    const double overlap = cv::countNonZero(valid) / static_cast<double>(fi.total());
    ASSERT_GT(overlap, 0.1) << i << "," << j;
    // Bilinear resampling of a smooth image: well under one grey level.
    EXPECT_LT(MeanAbsDiff(fi, warped, valid), 0.8) << i << "," << j;
    // A frame compared with the wrong neighbour is very different (the
    // comparison has teeth).
    const cv::Mat other = sim.RenderFrame(j == 23 ? 0 : j + 1);
    cv::Mat valid_wrong;
    const cv::Mat wrong = WarpInto(sim, i, j, other, &valid_wrong);
    EXPECT_GT(MeanAbsDiff(fi, wrong, valid), 5.0) << i << "," << j;
  }
}

TEST(SimScan, RegistrationRecoversTheTruthToSubPixel) {
  // An affine ECC alignment of two neighbours (sensor noise on, no bees)
  // lands within 0.05 px of the true relative transform: the rendering is
  // consistent with truth.csv to the accuracy the KLT is tested at.
  SimOptions o = FlatLight(NoBees(Small()));
  o.lighting.noise_sigma = 2;
  const SimScan sim(o);
  // (ECC itself is the weak link next to the bright wood edge of the bottom
  // row: there it trades y scale for shift, so these pairs avoid it.)
  for (const auto& [i, j] : std::vector<std::pair<size_t, size_t>>{{0, 1}, {8, 9}, {21, 22}}) {
    const cv::Mat fi = sim.RenderFrame(i), fj = sim.RenderFrame(j);
    const Affine2 truth = sim.true_pose(i).Inverse() * sim.true_pose(j);  // pixels of j -> pixels of i
    // Pixels of j that frame i sees.
    cv::Mat mask(fj.size(), CV_8UC1, cv::Scalar(0));
    int u0 = fj.cols, u1 = 0;
    for (int v = 8; v < fj.rows - 8; ++v) {
      for (int u = 8; u < fj.cols - 8; ++u) {
        double x, y;
        truth.Apply(u, v, &x, &y);
        if (x > 8 && y > 8 && x < fi.cols - 9 && y < fi.rows - 9) {
          mask.at<uint8_t>(v, u) = 255;
          u0 = std::min(u0, u);
          u1 = std::max(u1, u);
        }
      }
    }
    cv::Mat warp = (cv::Mat_<float>(2, 3) << truth.a, truth.b, truth.tx + 0.8, truth.c, truth.d, truth.ty - 0.5);
    cv::findTransformECC(fj, fi, warp, cv::MOTION_AFFINE,
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 200, 1e-7), mask, 1);
    double worst = 0;
    // Worst displacement error over the corners of the overlap.
    for (const auto& [u, v] : std::vector<std::pair<double, double>>{{u0, 8}, {u1, 8}, {u0, 351}, {u1, 351}}) {
      double x, y;
      truth.Apply(u, v, &x, &y);
      const double ex = warp.at<float>(0, 0) * u + warp.at<float>(0, 1) * v + warp.at<float>(0, 2) - x;
      const double ey = warp.at<float>(1, 0) * u + warp.at<float>(1, 1) * v + warp.at<float>(1, 2) - y;
      worst = std::max(worst, std::hypot(ex, ey));
    }
    EXPECT_LT(worst, 0.05) << "pair " << i << "," << j;
  }
}

TEST(SimScan, RenderingIsSmoothInThePose) {
  const SimScan sim(FlatLight(NoBees(Small())));
  const Affine2 pose = sim.true_pose(9);
  const double t = sim.frame_time_s(9);
  const cv::Mat base = sim.RenderView(pose, t, 9);
  EXPECT_EQ(cv::norm(base, sim.RenderFrame(9), cv::NORM_INF), 0);
  // A hundredth of a pixel moves no pixel by more than rounding and slope.
  const cv::Mat nudged = sim.RenderView(Affine2::Translation(0.01, 0.007) * pose, t, 9);
  EXPECT_LE(cv::norm(base, nudged, cv::NORM_INF), 3);
  // A sub-pixel shift equals the resampled frame.
  const Affine2 shift = Affine2::Translation(0.37, -0.61);
  const cv::Mat shifted = sim.RenderView(pose * shift, t, 9);
  // shifted(u) = world(pose(u + s)) = base(u + s)
  const cv::Mat m = (cv::Mat_<double>(2, 3) << 1, 0, 0.37, 0, 1, -0.61);
  cv::Mat resampled;
  cv::warpAffine(base, resampled, m, base.size(), cv::INTER_CUBIC | cv::WARP_INVERSE_MAP, cv::BORDER_REPLICATE);
  const cv::Rect inner(4, 4, base.cols - 8, base.rows - 8);
  cv::Mat d;
  cv::absdiff(shifted(inner), resampled(inner), d);
  EXPECT_LT(cv::mean(d)[0], 0.6);
}

TEST(SimScan, ImageIsTexturedEverywhere) {
  // Registration needs gradients in every part of the comb, not just on walls.
  const SimScan sim(NoBees(Small()));
  const cv::Mat f = sim.RenderFrame(12);
  cv::Mat gx, gy, mag;
  cv::Sobel(f, gx, CV_32F, 1, 0);
  cv::Sobel(f, gy, CV_32F, 0, 1);
  cv::magnitude(gx, gy, mag);
  int textured = 0, blocks = 0;
  for (int y = 0; y + 40 <= f.rows; y += 40) {
    for (int x = 0; x + 40 <= f.cols; x += 40) {
      ++blocks;
      if (cv::mean(mag(cv::Rect(x, y, 40, 40)))[0] > 8) ++textured;
    }
  }
  EXPECT_GT(textured, 0.9 * blocks);
  double lo, hi;
  cv::minMaxLoc(f, &lo, &hi);
  EXPECT_GT(hi - lo, 100);
}

TEST(SimScan, EdgeFramesShowTheWoodenFrame) {
  // The small preset overruns the comb by 1.5 mm (37 px): frame 0's top-left
  // corner is bright wood, an interior frame's top rows are comb.
  const SimScan sim(FlatLight(NoBees(Small())));
  const cv::Mat corner = sim.RenderFrame(0);
  const cv::Mat interior = sim.RenderFrame(12);  // row 1
  // The edge meanders by up to 0.8 mm (20 px), so look at the outer 10 px.
  EXPECT_GT(cv::mean(corner(cv::Rect(100, 0, 400, 10)))[0], 150);
  EXPECT_GT(cv::mean(corner(cv::Rect(0, 100, 10, 200)))[0], 150);
  EXPECT_LT(cv::mean(interior(cv::Rect(100, 0, 400, 10)))[0], 120);
}

TEST(SimScan, SixteenBitIsEightBitScaled) {
  SimOptions o = FlatLight(Small());
  const SimScan eight(o);
  o.sixteen_bit = true;
  const SimScan sixteen(o);
  const cv::Mat a = eight.RenderFrame(5), b = sixteen.RenderFrame(5);
  ASSERT_EQ(b.type(), CV_16UC1);
  cv::Mat b8;
  b.convertTo(b8, CV_8UC1, 1.0 / 257.0);
  EXPECT_LE(cv::norm(a, b8, cv::NORM_INF), 1);
  EXPECT_GT(cv::mean(b)[0], 50 * 257);
}

TEST(SimScan, LightingChangesBetweenRows) {
  SimOptions o = NoBees(Small());
  o.lighting.noise_sigma = 0;
  const SimScan sim(o);
  const SimScan flat(FlatLight(NoBees(Small())));
  // Same view, lit as row 0 and as row 1.
  const cv::Mat row0 = sim.RenderView(sim.true_pose(12), 0, 3);
  const cv::Mat row1 = sim.RenderView(sim.true_pose(12), 0, 12);
  EXPECT_GT(std::abs(cv::mean(row0)[0] - cv::mean(row1)[0]) + MeanAbsDiff(row0, row1, cv::Mat()), 2.0);
  // Vignetting: corners darker than the centre, relative to flat lighting.
  const cv::Mat lit = sim.RenderFrame(12), plain = flat.RenderFrame(12);
  cv::Mat ratio;
  cv::divide(lit, plain + 1, ratio, 1, CV_32F);
  const double centre = cv::mean(ratio(cv::Rect(280, 140, 80, 80)))[0];
  const double corner = cv::mean(ratio(cv::Rect(0, 0, 60, 40)))[0];
  EXPECT_LT(corner, 0.92 * centre);
}

// ---------------------------------------------------------------- bees

double HeatCoverage(const cv::Mat& heat) { return cv::mean(heat)[0] / 255.0; }

TEST(SimBees, NoBeesMeansEmptyHeatmaps) {
  const SimScan sim(NoBees(Small()));
  EXPECT_EQ(sim.bee_count(), 0u);
  for (size_t k : {0u, 12u, 23u}) {
    cv::Mat heat;
    sim.RenderFrame(k, &heat);
    ASSERT_EQ(heat.type(), CV_8UC1);
    ASSERT_EQ(heat.size(), cv::Size(640, 360));
    EXPECT_EQ(cv::countNonZero(heat), 0);
  }
}

TEST(SimBees, HeatmapCoverageMatchesTheOption) {
  // Many small bees spread evenly: the bee-covered share of the frames is the
  // union of independent bodies, 1 - exp(-coverage).
  SimOptions o = Small();
  o.bees.cluster_fraction = 0;
  o.bees.body_length_mm = 4;
  o.bees.body_width_mm = 1.4;
  o.bees.coverage = 0.3;
  o.comb.margin_mm = 10;  // frames that overrun the comb see fewer bees
  const SimScan sim(o);
  EXPECT_GT(sim.bee_count(), 100u);
  double sum = 0;
  for (size_t k = 0; k < sim.frame_count(); ++k) {
    cv::Mat heat;
    sim.RenderFrame(k, &heat);
    sum += HeatCoverage(heat);
  }
  const double mean = sum / static_cast<double>(sim.frame_count());
  RecordProperty("heat_coverage", std::to_string(mean));
  // A few bees sit head-first in cells and show less: slightly below.
  EXPECT_NEAR(mean, 1 - std::exp(-o.bees.coverage), 0.04);
}

TEST(SimBees, HeatmapMarksTheBees) {
  // Where the heatmap says bee, the image differs from the bee-free comb;
  // where it says none, it is the comb.
  const SimOptions o = FlatLight(Small());
  const SimScan with(o), without(NoBees(o));
  ASSERT_GT(with.bee_count(), 0u);
  double changed_on_bees = 0, changed_off_bees = 0;
  int frames = 0;
  for (size_t k = 0; k < with.frame_count(); k += 3) {
    cv::Mat heat;
    const cv::Mat a = with.RenderFrame(k, &heat), b = without.RenderFrame(k);
    const cv::Mat on = heat > 250, off = heat == 0;
    cv::Mat off_far;  // away from bee edges, legs and shadows
    cv::erode(off, off_far, cv::Mat(), cv::Point(-1, -1), 30);
    if (cv::countNonZero(on) < 1000 || cv::countNonZero(off_far) < 1000) continue;
    ++frames;
    changed_on_bees += MeanAbsDiff(a, b, on);
    changed_off_bees += MeanAbsDiff(a, b, off_far);
  }
  ASSERT_GT(frames, 2);
  EXPECT_GT(changed_on_bees / frames, 15);
  EXPECT_LT(changed_off_bees / frames, 0.5);
}

TEST(SimBees, DenseClustersOccludeWholeFrames) {
  const SimScan sim(SimOptions::Preset("dense").value());
  double lo = 1, hi = 0;
  for (size_t k = 0; k < sim.frame_count(); ++k) {
    cv::Mat heat;
    sim.RenderFrame(k, &heat);
    const double c = HeatCoverage(heat);
    lo = std::min(lo, c);
    hi = std::max(hi, c);
  }
  EXPECT_GT(hi, 0.8);
  EXPECT_LT(lo, 0.5);
}

TEST(SimBees, BeesMoveBetweenFrames) {
  SimOptions o = FlatLight(Small());
  o.bees.still_fraction = 0;
  o.bees.cluster_fraction = 0;
  const SimScan moving(o);
  o.bees.still_fraction = 1;
  const SimScan still(o);
  // The same view one frame interval apart.
  const double dt = o.gantry.frame_interval_s;
  auto changed_share = [&](const SimScan& sim) {
    double changed = 0, covered = 0;
    for (size_t k = 0; k < sim.frame_count(); k += 2) {
      cv::Mat h0, h1;
      sim.RenderView(sim.true_pose(k), sim.frame_time_s(k), k, &h0);
      sim.RenderView(sim.true_pose(k), sim.frame_time_s(k) + dt, k, &h1);
      cv::Mat d;
      cv::absdiff(h0, h1, d);
      changed += cv::countNonZero(d > 128);
      covered += cv::countNonZero(h0 > 128);
    }
    return covered > 0 ? changed / covered : 0.0;
  };
  EXPECT_GT(changed_share(moving), 0.1);
  EXPECT_EQ(changed_share(still), 0.0);
}

// ---------------------------------------------------------------- positions

TEST(SimOdometry, PositionsCoverEveryFrame) {
  const SimScan sim(Small());
  const auto& p = sim.positions();
  ASSERT_GT(p.size(), 10u);
  EXPECT_LT(p.front().timestamp_ns, sim.frame_timestamp_ns(0) - 200'000'000);
  EXPECT_GT(p.back().timestamp_ns, sim.frame_timestamp_ns(sim.frame_count() - 1) + 200'000'000);
  for (size_t i = 1; i < p.size(); ++i) ASSERT_GT(p[i].timestamp_ns, p[i - 1].timestamp_ns);
  // Report rate as configured.
  const double rate = (p.size() - 1) / ((p.back().timestamp_ns - p.front().timestamp_ns) * 1e-9);
  EXPECT_NEAR(rate, Small().gantry.report_rate_hz, 0.5);
}

TEST(SimOdometry, NoErrorsMeansExactPositions) {
  const SimScan sim(NoOdometryError(Small()));
  for (const auto& e : OdometryErrors(sim)) {
    EXPECT_NEAR(e[0], 0, 1e-6);
    EXPECT_NEAR(e[1], 0, 1e-6);
  }
  // The gantry's path through the reports is continuous (no jumps anywhere).
  const auto& p = sim.positions();
  const double v = Small().gantry.width * 0.25 * 0.04 / 0.25;  // mm/s
  for (size_t i = 1; i < p.size(); ++i) {
    const double dt = (p[i].timestamp_ns - p[i - 1].timestamp_ns) * 1e-9;
    EXPECT_LT(std::hypot(p[i].x_mm - p[i - 1].x_mm, p[i].y_mm - p[i - 1].y_mm), 2.0 * v * dt + 1e-9) << i;
  }
}

TEST(SimOdometry, ScaleErrorGrowsLinearly) {
  SimOptions o = NoOdometryError(Small());
  o.odometry.scale_error_x = 0.01;
  o.odometry.scale_error_y = -0.005;
  const SimScan sim(o);
  const auto errors = OdometryErrors(sim);
  double max_x = 0;
  for (size_t k = 0; k < errors.size(); ++k) {
    EXPECT_NEAR(errors[k][0], 0.01 * sim.true_position_mm(k)[0], 1e-6);
    EXPECT_NEAR(errors[k][1], -0.005 * sim.true_position_mm(k)[1], 1e-6);
    max_x = std::max(max_x, std::abs(errors[k][0]));
  }
  EXPECT_GT(max_x, 0.3);
}

TEST(SimOdometry, BacklashDependsOnTheDirection) {
  SimOptions o = NoOdometryError(Small());
  o.odometry.backlash_mm = 0.1;
  const SimScan sim(o);
  const auto errors = OdometryErrors(sim);
  for (size_t k = 0; k < errors.size(); ++k) {
    EXPECT_NEAR(errors[k][0], -RowDirection(sim, k) * 0.05, 1e-6) << k;
    EXPECT_NEAR(errors[k][1], 0, 1e-6);
  }
}

TEST(SimOdometry, ClockOffsetLooksLikeADirectionalShift) {
  SimOptions o = NoOdometryError(Small());
  o.odometry.clock_offset_ms = 5;
  const SimScan sim(o);
  const double speed = o.gantry.width * (1 - o.gantry.overlap_x) * o.gantry.pixel_size_um / 1000 /
                       o.gantry.frame_interval_s;
  const auto errors = OdometryErrors(sim);
  for (size_t k = 0; k < errors.size(); ++k) {
    EXPECT_NEAR(errors[k][0], RowDirection(sim, k) * speed * 0.005, 1e-6) << k;
    EXPECT_NEAR(errors[k][1], 0, 1e-6);
  }
}

TEST(SimOdometry, RowDriftIsConstantWithinARow) {
  SimOptions o = NoOdometryError(Small());
  o.gantry.rows = 6;
  o.odometry.row_drift_mm = 0.1;
  const SimScan sim(o);
  const auto errors = OdometryErrors(sim);
  std::map<int, std::array<double, 2>> per_row;
  for (size_t k = 0; k < errors.size(); ++k) {
    const int r = sim.row_of(k);
    if (!per_row.count(r)) per_row[r] = errors[k];
    EXPECT_NEAR(errors[k][0], per_row[r][0], 1e-9);
    EXPECT_NEAR(errors[k][1], per_row[r][1], 1e-9);
  }
  double spread = 0;
  for (const auto& [r, e] : per_row) spread += std::abs(e[0]) + std::abs(e[1]);
  EXPECT_GT(spread, 0.1);
  EXPECT_EQ(per_row[0][0], 0);  // drift starts at zero
}

TEST(SimOdometry, NoiseHasTheConfiguredSize) {
  SimOptions o = NoOdometryError(Small());
  o.gantry.rows = 10;
  o.gantry.cols = 30;
  o.odometry.noise_mm = 0.01;
  const SimScan sim(o);
  double sq = 0;
  const auto errors = OdometryErrors(sim);
  for (const auto& e : errors) sq += e[0] * e[0] + e[1] * e[1];
  const double rms = std::sqrt(sq / (2.0 * errors.size()));
  // Interpolating between two noisy reports shrinks the noise by up to 1/sqrt(2).
  EXPECT_GT(rms, 0.6 * 0.01);
  EXPECT_LT(rms, 1.15 * 0.01);
}

TEST(SimOdometry, JumpsArePersistentSteps) {
  SimOptions o = NoOdometryError(Small());
  o.gantry.rows = 6;
  o.odometry.jump_probability = 0.1;
  o.odometry.jump_mm = 0.5;
  const SimScan sim(o);
  const auto errors = OdometryErrors(sim);
  int steps = 0;
  for (size_t k = 1; k < errors.size(); ++k) {
    const double d = std::hypot(errors[k][0] - errors[k - 1][0], errors[k][1] - errors[k - 1][1]);
    if (d > 1e-6) {
      ++steps;
      // One or (rarely) two jumps of jump_mm along an axis.
      EXPECT_TRUE(std::abs(d - 0.5) < 1e-6 || std::abs(d - 1.0) < 1e-6 || std::abs(d - std::sqrt(0.5)) < 1e-6) << d;
    }
  }
  EXPECT_GT(steps, 0);
  EXPECT_LT(steps, 15);
}

TEST(SimOdometry, SquarenessCouplesXIntoY) {
  SimOptions o = NoOdometryError(Small());
  o.odometry.squareness_rad = 0.002;
  const SimScan sim(o);
  const auto errors = OdometryErrors(sim);
  for (size_t k = 0; k < errors.size(); ++k) {
    EXPECT_NEAR(errors[k][1], 0.002 * sim.true_position_mm(k)[0], 1e-6);
  }
}

// ---------------------------------------------------------------- writing

std::map<std::string, std::string> ReadTree(const fs::path& dir) {
  std::map<std::string, std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(dir)) {
    if (!e.is_regular_file()) continue;
    std::ifstream in(e.path(), std::ios::binary);
    files[fs::relative(e.path(), dir).string()] =
        std::string(std::istreambuf_iterator<char>(in), std::istreambuf_iterator<char>());
  }
  return files;
}

TEST(WriteSimScan, WritesALoadableScanIndependentOfThreads) {
  const fs::path root = testing::TempDir("sim_write");
  SimOptions o = Small();
  size_t calls = 0, last_done = 0, last_total = 0;
  const Status one = WriteSimScan(o, root / "one", 1, [&](size_t done, size_t total) {
    ++calls;
    EXPECT_EQ(done, last_done + 1);
    last_done = done;
    last_total = total;
  });
  ASSERT_TRUE(one.ok()) << one.error().message;
  EXPECT_EQ(calls, 24u);
  EXPECT_EQ(last_total, 24u);
  const Status two = WriteSimScan(o, root / "two", 3);
  ASSERT_TRUE(two.ok()) << two.error().message;

  const auto a = ReadTree(root / "one"), b = ReadTree(root / "two");
  ASSERT_EQ(a.size(), b.size());
  for (const auto& [name, content] : a) {
    ASSERT_TRUE(b.count(name)) << name;
    // scan.json is the same too: nothing in it depends on the run.
    EXPECT_TRUE(content == b.at(name)) << name << " differs between 1 and 3 threads";
  }
  EXPECT_TRUE(a.count("truth.csv"));
  EXPECT_TRUE(a.count("positions.csv"));

  const auto scan = LoadScan(root / "one");
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  for (const auto& issue : scan->issues) ADD_FAILURE() << issue.ToString();
  const SimScan sim(o);
  ASSERT_EQ(scan->frames.size(), 24u);
  EXPECT_EQ(scan->meta.width, 640);
  EXPECT_EQ(scan->meta.height, 360);
  EXPECT_EQ(scan->meta.scan_id, o.scan_id);
  EXPECT_DOUBLE_EQ(scan->meta.mm_to_px[0], 25.0);
  EXPECT_TRUE(scan->has_heatmaps);
  ASSERT_TRUE(scan->has_truth);
  ASSERT_EQ(scan->truth.size(), 24u);
  for (size_t k = 0; k < 24; ++k) {
    EXPECT_EQ(scan->frames[k].timestamp_ns, sim.frame_timestamp_ns(k));
    const auto t = sim.true_pose(k).ToArray(), r = scan->truth[k].ToArray();
    for (int i = 0; i < 6; ++i) EXPECT_NEAR(r[i], t[i], 1e-6);
    ASSERT_TRUE(scan->frame_position_mm[k].has_value()) << k;
    const auto p = Interpolate(sim.positions(), sim.frame_timestamp_ns(k));
    EXPECT_NEAR((*scan->frame_position_mm[k])[0], p[0], 1e-5);
    EXPECT_NEAR((*scan->frame_position_mm[k])[1], p[1], 1e-5);
  }
  const auto image = LoadFrameImage(*scan, 7);
  ASSERT_TRUE(image.ok()) << image.error().message;
  EXPECT_EQ(cv::norm(*image, sim.RenderFrame(7), cv::NORM_INF), 0);
  const auto heat = LoadHeatmap(*scan, 7);
  ASSERT_TRUE(heat.ok()) << heat.error().message;
  cv::Mat expected_heat;
  sim.RenderFrame(7, &expected_heat);
  EXPECT_EQ(cv::norm(*heat, expected_heat, cv::NORM_INF), 0);
}

TEST(WriteSimScan, InvalidOptionsAreAnError) {
  SimOptions o = Small();
  o.gantry.overlap_x = 1.5;
  const Status s = WriteSimScan(o, testing::TempDir("sim_invalid") / "scan", 1);
  ASSERT_FALSE(s.ok());
  EXPECT_NE(s.error().message.find("gantry.overlap_x"), std::string::npos);
}

}  // namespace
}  // namespace combwatch::sim
