#include "core/registration/weights.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

constexpr float kExact = 1e-6f;

// A size x size heatmap with no bee but one fully confident bee pixel.
cv::Mat SingleBee(int size, cv::Point bee) {
  cv::Mat heatmap(size, size, CV_8UC1, cv::Scalar(0));
  heatmap.at<uint8_t>(bee) = 255;
  return heatmap;
}

float At(const cv::Mat& weight, int x, int y) { return weight.at<float>(y, x); }

TEST(WeightsDistance, SingleBeePixelGivesSquaredClippedRamp) {
  const cv::Point bee(100, 100);
  const cv::Mat weight = BeeWeightFromHeatmap(SingleBee(201, bee), WeightOptions{});
  ASSERT_EQ(weight.type(), CV_32FC1);
  ASSERT_EQ(weight.size(), cv::Size(201, 201));

  EXPECT_EQ(At(weight, 100, 100), 0.0f);
  // Along a row, distance d: (d / 50)^2, and 1 from 50 on.
  for (int d : {1, 2, 10, 25, 49}) {
    const float expected = static_cast<float>((d / 50.0) * (d / 50.0));
    EXPECT_NEAR(At(weight, 100 + d, 100), expected, kExact) << "d=" << d;
    EXPECT_NEAR(At(weight, 100 - d, 100), expected, kExact) << "d=" << d;
    EXPECT_NEAR(At(weight, 100, 100 + d), expected, kExact) << "d=" << d;
  }
  EXPECT_NEAR(At(weight, 150, 100), 1.0f, kExact);
  EXPECT_NEAR(At(weight, 160, 100), 1.0f, kExact);
  EXPECT_NEAR(At(weight, 0, 0), 1.0f, kExact);  // 141 px away
  // The distance is Euclidean, not chamfer: (3, 4) is 5 away -> 0.01;
  // (30, 40) is 50 away -> 1; (1, 1) is sqrt(2) away -> 2 / 2500.
  EXPECT_NEAR(At(weight, 103, 104), 0.01f, kExact);
  EXPECT_NEAR(At(weight, 130, 140), 1.0f, kExact);
  EXPECT_NEAR(At(weight, 101, 101), 2.0f / 2500.0f, kExact);
  EXPECT_NEAR(At(weight, 120, 115), static_cast<float>((400.0 + 225.0) / 2500.0), kExact);
}

TEST(WeightsDistance, UnsquaredAndOtherClip) {
  WeightOptions options;
  options.square = false;
  options.clip_px = 10;
  const cv::Mat weight = BeeWeightFromHeatmap(SingleBee(41, {20, 20}), options);
  EXPECT_EQ(At(weight, 20, 20), 0.0f);
  EXPECT_NEAR(At(weight, 23, 20), 0.3f, kExact);
  EXPECT_NEAR(At(weight, 23, 24), 0.5f, kExact);
  EXPECT_NEAR(At(weight, 29, 20), 0.9f, kExact);
  EXPECT_NEAR(At(weight, 30, 20), 1.0f, kExact);
  EXPECT_NEAR(At(weight, 40, 20), 1.0f, kExact);
}

TEST(WeightsDistance, MatchesBruteForceEuclideanDistance) {
  cv::Mat heatmap(30, 40, CV_8UC1, cv::Scalar(0));
  cv::circle(heatmap, {8, 7}, 3, cv::Scalar(200), cv::FILLED);
  cv::rectangle(heatmap, cv::Rect(25, 18, 6, 4), cv::Scalar(255), cv::FILLED);
  heatmap.at<uint8_t>(29, 0) = 100;
  WeightOptions options;
  options.clip_px = 12;
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, options);

  std::vector<cv::Point> bees;
  for (int y = 0; y < heatmap.rows; ++y)
    for (int x = 0; x < heatmap.cols; ++x)
      if (heatmap.at<uint8_t>(y, x) / 255.0 > options.threshold) bees.emplace_back(x, y);
  ASSERT_FALSE(bees.empty());
  for (int y = 0; y < heatmap.rows; ++y) {
    for (int x = 0; x < heatmap.cols; ++x) {
      double nearest = std::numeric_limits<double>::infinity();
      for (const cv::Point& b : bees) nearest = std::min(nearest, std::hypot(x - b.x, y - b.y));
      const double ramp = std::min(nearest, options.clip_px) / options.clip_px;
      ASSERT_NEAR(At(weight, x, y), ramp * ramp, 1e-5) << "at (" << x << ", " << y << ")";
    }
  }
}

TEST(WeightsThreshold, BeeMeansConfidenceStrictlyAboveThreshold) {
  // 51 / 255 == 0.2 exactly: not above the default threshold 0.2, so not bee.
  cv::Mat heatmap(21, 21, CV_8UC1, cv::Scalar(0));
  heatmap.at<uint8_t>(10, 10) = 51;
  cv::Mat weight = BeeWeightFromHeatmap(heatmap, WeightOptions{});
  EXPECT_EQ(cv::countNonZero(weight != 1.0f), 0) << "51 must not count as bee at threshold 0.2";
  EXPECT_EQ(BeeShare(heatmap, 0.2), 0.0);

  // 52 / 255 > 0.2: a bee.
  heatmap.at<uint8_t>(10, 10) = 52;
  weight = BeeWeightFromHeatmap(heatmap, WeightOptions{});
  EXPECT_EQ(At(weight, 10, 10), 0.0f);
  EXPECT_NEAR(At(weight, 11, 10), 1.0f / 2500.0f, kExact);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2), 1.0 / (21 * 21));
}

TEST(WeightsThreshold, ZeroThresholdMakesAnyConfidenceABee) {
  cv::Mat heatmap(5, 5, CV_8UC1, cv::Scalar(0));
  heatmap.at<uint8_t>(2, 2) = 1;
  WeightOptions options;
  options.threshold = 0.0;
  options.scheme = WeightScheme::kBinary;
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, options);
  EXPECT_EQ(At(weight, 2, 2), 0.0f);
  EXPECT_EQ(cv::countNonZero(weight), 24);
}

TEST(WeightsBinary, ZeroOnBeesOneElsewhere) {
  cv::Mat heatmap(20, 30, CV_8UC1, cv::Scalar(10));
  cv::rectangle(heatmap, cv::Rect(5, 5, 4, 3), cv::Scalar(255), cv::FILLED);
  WeightOptions options;
  options.scheme = WeightScheme::kBinary;
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, options);
  ASSERT_EQ(weight.type(), CV_32FC1);
  ASSERT_EQ(weight.size(), heatmap.size());
  for (int y = 0; y < weight.rows; ++y) {
    for (int x = 0; x < weight.cols; ++x) {
      const bool bee = cv::Rect(5, 5, 4, 3).contains({x, y});
      ASSERT_EQ(At(weight, x, y), bee ? 0.0f : 1.0f) << "at (" << x << ", " << y << ")";
    }
  }
}

TEST(WeightsNone, AllOnesWhateverTheHeatmap) {
  cv::Mat heatmap(12, 17, CV_8UC1, cv::Scalar(255));
  WeightOptions options;
  options.scheme = WeightScheme::kNone;
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, options);
  ASSERT_EQ(weight.type(), CV_32FC1);
  ASSERT_EQ(weight.size(), heatmap.size());
  EXPECT_EQ(cv::countNonZero(weight != 1.0f), 0);
}

TEST(WeightsDistance, NoBeeGivesAllOnes) {
  const cv::Mat heatmap(15, 25, CV_8UC1, cv::Scalar(40));  // 40 / 255 < 0.2 everywhere
  for (WeightScheme scheme : {WeightScheme::kBinary, WeightScheme::kDistance}) {
    WeightOptions options;
    options.scheme = scheme;
    const cv::Mat weight = BeeWeightFromHeatmap(heatmap, options);
    ASSERT_EQ(weight.type(), CV_32FC1);
    ASSERT_EQ(weight.size(), heatmap.size());
    EXPECT_EQ(cv::countNonZero(weight != 1.0f), 0) << WeightSchemeName(scheme);
  }
}

TEST(WeightsDistance, AllBeeGivesAllZeros) {
  const cv::Mat heatmap(8, 9, CV_8UC1, cv::Scalar(255));
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, WeightOptions{});
  EXPECT_EQ(cv::countNonZero(weight), 0);
}

TEST(WeightsDistance, RandomHeatmapStaysInUnitRangeAndZeroOnBees) {
  cv::Mat heatmap(64, 80, CV_8UC1);
  cv::RNG rng(7);
  rng.fill(heatmap, cv::RNG::UNIFORM, 0, 256);
  const cv::Mat weight = BeeWeightFromHeatmap(heatmap, WeightOptions{});
  double lo = 0, hi = 0;
  cv::minMaxLoc(weight, &lo, &hi);
  EXPECT_GE(lo, 0.0);
  EXPECT_LE(hi, 1.0);
  const cv::Mat bee = heatmap > 51;  // v / 255 > 0.2
  cv::Mat weight_on_bees;  // zeros where not bee
  weight.copyTo(weight_on_bees, bee);
  EXPECT_EQ(cv::countNonZero(weight_on_bees), 0);
  EXPECT_GT(cv::countNonZero(weight), 0);
}

TEST(WeightsScheme, NamesRoundTrip) {
  for (WeightScheme scheme : {WeightScheme::kNone, WeightScheme::kBinary, WeightScheme::kDistance}) {
    WeightScheme parsed = WeightScheme::kNone;
    ASSERT_TRUE(ParseWeightScheme(WeightSchemeName(scheme), &parsed)) << WeightSchemeName(scheme);
    EXPECT_EQ(parsed, scheme);
  }
  EXPECT_STREQ(WeightSchemeName(WeightScheme::kNone), "none");
  EXPECT_STREQ(WeightSchemeName(WeightScheme::kBinary), "binary");
  EXPECT_STREQ(WeightSchemeName(WeightScheme::kDistance), "distance");
}

TEST(WeightsScheme, UnknownNameIsRejectedAndLeavesSchemeAlone) {
  WeightScheme scheme = WeightScheme::kBinary;
  for (const char* name : {"", "Distance", "dist", "distance ", "gaussian"}) {
    EXPECT_FALSE(ParseWeightScheme(name, &scheme)) << "'" << name << "'";
    EXPECT_EQ(scheme, WeightScheme::kBinary);
  }
  EXPECT_FALSE(ParseWeightScheme("none", nullptr));
}

TEST(WeightsOptions, DefaultsAreValid) {
  std::string error = "untouched";
  EXPECT_TRUE(WeightOptions{}.IsValid(&error));
  EXPECT_TRUE(WeightOptions{}.IsValid(nullptr));
}

TEST(WeightsOptions, InvalidFieldIsNamed) {
  struct Case {
    WeightOptions options;
    const char* field;
  };
  std::vector<Case> cases;
  for (double t : {-0.01, 1.0, 1.5, std::nan("")}) {
    WeightOptions o;
    o.threshold = t;
    cases.push_back({o, "threshold"});
  }
  for (double c : {0.0, -5.0, std::nan(""), std::numeric_limits<double>::infinity()}) {
    WeightOptions o;
    o.clip_px = c;
    cases.push_back({o, "clip_px"});
  }
  for (const Case& c : cases) {
    std::string error;
    EXPECT_FALSE(c.options.IsValid(&error)) << c.field;
    EXPECT_NE(error.find(c.field), std::string::npos) << error;
    EXPECT_FALSE(c.options.IsValid(nullptr));
  }
  WeightOptions edge;
  edge.threshold = 0.0;
  edge.clip_px = 0.5;
  EXPECT_TRUE(edge.IsValid(nullptr));
}

TEST(WeightsBeeShare, WholeImageAndRoi) {
  cv::Mat heatmap(10, 10, CV_8UC1, cv::Scalar(0));
  heatmap(cv::Rect(0, 0, 5, 5)).setTo(255);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2), 0.25);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2, cv::Rect(0, 0, 5, 5)), 1.0);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2, cv::Rect(5, 5, 5, 5)), 0.0);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2, cv::Rect(0, 0, 10, 5)), 0.5);
  // A roi reaching outside the image counts only its part inside.
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2, cv::Rect(-5, -5, 10, 10)), 1.0);
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.2, cv::Rect(20, 20, 5, 5)), 0.0);
  // Full confidence is above any valid threshold.
  EXPECT_DOUBLE_EQ(BeeShare(heatmap, 0.99), 0.25);
  EXPECT_DOUBLE_EQ(BeeShare(cv::Mat(), 0.2), 0.0);
}

}  // namespace
}  // namespace combwatch
