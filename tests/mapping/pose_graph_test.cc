#include "core/posegraph/pose_graph.h"

#include <cmath>
#include <cstdio>

#include <gtest/gtest.h>

#include "sim/fixtures/synthetic_graph.h"

namespace combwatch {
namespace {

bench::SyntheticGraphOptions SmallGraph() {
  bench::SyntheticGraphOptions o;
  o.rows = 3;
  o.cols = 20;
  o.width = 640;
  o.height = 360;
  o.step_x_px = 160;
  o.step_y_px = 288;
  o.intra_steps = 2;
  o.max_edges = 0;
  o.noise_px = 0.02;
  o.outlier_share = 0.0;
  o.outlier_px = 135;
  o.odometry_scale_error = 0.005;
  return o;
}

TEST(PoseGraph, RecoversTruthFromNoisyEdges) {
  const auto g = bench::MakeSyntheticGraph(SmallGraph());
  size_t outliers = 0;
  for (bool b : g.outlier) outliers += b;
  auto s = SolvePoseGraph(g.odometry, g.edges, 640, 360, GraphOptions{});
  ASSERT_TRUE(s.ok()) << s.error().message;
  const double before = bench::PoseRmsPx(g.odometry, g.truth, 640, 360);
  const double after = bench::PoseRmsPx(s->poses, g.truth, 640, 360);
  EXPECT_GT(before, 5.0);
  EXPECT_LT(after, 0.5);
  // Node 0 is the gauge: its odometry translation and rotation exactly,
  // its scale and shear regularised like every node's.
  EXPECT_EQ(s->poses[0].tx, g.odometry[0].tx);
  EXPECT_EQ(s->poses[0].ty, g.odometry[0].ty);
  EXPECT_EQ(s->poses[0].c - s->poses[0].b, g.odometry[0].c - g.odometry[0].b);
  EXPECT_LT(std::abs(Decompose(s->poses[0]).ScaleDeviation()), 0.002);
  // The outliers keep their cell-sized residual; the rest fit.
  for (size_t e = 0; e < g.edges.size(); ++e) {
    if (g.outlier[e]) EXPECT_GT(s->edge_residual_px[e], 10.0) << e;
    else EXPECT_LT(s->edge_residual_px[e], 0.5) << e;
  }
  EXPECT_EQ(s->inliers, g.edges.size() - outliers);
  EXPECT_GE(s->rounds, 2);
}

// Cell-sized wrong edges (a pair registered one comb cell off): the robust
// loss and the rejection of gross outliers keep them out of the map.
TEST(PoseGraph, RejectsCellSizedOutliers) {
  auto o = SmallGraph();
  o.outlier_share = 0.04;
  const auto g = bench::MakeSyntheticGraph(o);
  size_t outliers = 0;
  for (bool b : g.outlier) outliers += b;
  ASSERT_GE(outliers, 3u);
  auto s = SolvePoseGraph(g.odometry, g.edges, 640, 360, GraphOptions{});
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_LT(bench::PoseRmsPx(s->poses, g.truth, 640, 360), 0.5);
  for (size_t e = 0; e < g.edges.size(); ++e) {
    EXPECT_EQ(s->rejected[e], bool(g.outlier[e])) << e;
  }
  EXPECT_EQ(s->rejected_count, outliers);
  // Without the rejection the constant Huber pull of the outliers remains.
  GraphOptions keep;
  keep.reject_factor = 0;
  auto k = SolvePoseGraph(g.odometry, g.edges, 640, 360, keep);
  ASSERT_TRUE(k.ok());
  EXPECT_EQ(k->rejected_count, 0u);
  for (size_t e = 0; e < g.edges.size(); ++e) EXPECT_FALSE(k->rejected[e]) << e;
  // ... and that pull is what the rejection removes: the map is worse without
  // it (measured here: 0.217 px with, 0.255 px without).
  const double with = bench::PoseRmsPx(s->poses, g.truth, 640, 360);
  const double without = bench::PoseRmsPx(k->poses, g.truth, 640, 360);
  std::printf("pose RMS with rejection %.4f px, without %.4f px\n", with, without);
  EXPECT_GT(without, with * 1.1);
}

// A frame that lost every visual edge sits where the odometry step from its
// neighbour puts it, not at its own drifted absolute odometry.
TEST(PoseGraph, NodeWithoutEdgesFollowsItsOdometryStep) {
  std::vector<Affine2> odometry = {Affine2::Translation(0, 0), Affine2::Translation(100, 0),
                                   Affine2::Translation(500, 40)};
  std::vector<GraphEdge> edges = {{0, 1, Affine2::Translation(103, 1)}};
  auto s = SolvePoseGraph(odometry, edges, 640, 360, GraphOptions{});
  ASSERT_TRUE(s.ok()) << s.error().message;
  // The step prior pulls the edge by (103 - 100) / 50^2.
  EXPECT_NEAR(s->poses[1].tx, 103, 1e-2);
  EXPECT_NEAR(s->poses[1].ty, 1, 1e-2);
  EXPECT_NEAR(s->poses[2].tx, 503, 1e-2);
  EXPECT_NEAR(s->poses[2].ty, 41, 1e-2);
  // Without the step prior only the absolute odometry holds it.
  GraphOptions absolute;
  absolute.odometry_step_sigma_px = 0;
  auto a = SolvePoseGraph(odometry, edges, 640, 360, absolute);
  ASSERT_TRUE(a.ok());
  EXPECT_NEAR(a->poses[2].tx, 500, 1e-6);
  EXPECT_NEAR(a->poses[2].ty, 40, 1e-6);
}

// The camera's scale jitters from frame to frame; frame 0's own (here 5e-4
// small) must not become the map's: held at the identity it put frame 29 of
// this 30-frame row of exact edges 2.3 px off, relative to frame 0.
TEST(PoseGraph, FrameZeroJitterDoesNotScaleTheMap) {
  const int n = 30;
  std::vector<Affine2> truth, odometry;
  for (int k = 0; k < n; ++k) {
    const double s = k == 0 ? 0.9995 : 1.0;
    truth.push_back({s, 0, 160.0 * k, 0, s, 0});
    odometry.push_back(Affine2::Translation(161.0 * k, 0));
  }
  std::vector<GraphEdge> edges;
  for (int k = 0; k < n; ++k)
    for (int d = 1; d <= 2 && k + d < n; ++d) edges.push_back({k, k + d, truth[size_t(k)].Inverse() * truth[size_t(k + d)]});
  auto s = SolvePoseGraph(odometry, edges, 640, 360, GraphOptions{});
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_LT(RelativePoseErrorPx(s->poses[0], s->poses[n - 1], truth[0], truth[n - 1], 640, 360), 1.0);
}

// A thin strip's edge constrains the translation at the strip's centre only:
// its rotation (0.01 rad, wrong) does not become frame 1's.
TEST(PoseGraph, ThinStripEdgeConstrainsTranslationOnly) {
  std::vector<Affine2> odometry = {Affine2::Identity(), Affine2::Translation(0, 300)};
  const double th = 0.01;
  Affine2 rotated{std::cos(th), -std::sin(th), 0, std::sin(th), std::cos(th), 300};
  GraphEdge strip{0, 1, rotated};
  strip.region = {0, 0, 640, 60};
  auto s = SolvePoseGraph(odometry, {strip}, 640, 360, GraphOptions{});
  ASSERT_TRUE(s.ok()) << s.error().message;
  EXPECT_LT(std::abs(Decompose(s->poses[1]).rotation_rad), 1e-3);
  // The strip's centre (320, 30) of frame 1 lands where the edge says.
  double x1, y1, x0, y0;
  s->poses[1].Apply(320, 30, &x1, &y1);
  rotated.Apply(320, 30, &x0, &y0);
  EXPECT_NEAR(x1, x0, 1e-2);
  EXPECT_NEAR(y1, y0, 1e-2);
}

TEST(PoseGraph, RegularisationPenalisesScaleNotRotation) {
  // One edge says frame 1 is rotated, another pair says it is scaled; with
  // a strong lambda_aff the rotation survives and the scale of both frames
  // stays near 1.
  const double th = 0.01;
  Affine2 rot{std::cos(th), -std::sin(th), 50, std::sin(th), std::cos(th), 0};
  Affine2 scaled{1.01, 0, 50, 0, 1.01, 0};
  GraphOptions o;
  o.lambda_aff = 10;
  o.lambda_rot = 0;  // the rotation step prior is tested below
  auto r = SolvePoseGraph({Affine2::Identity(), Affine2::Translation(50, 0)}, {{0, 1, rot}}, 640, 360, o);
  auto s = SolvePoseGraph({Affine2::Identity(), Affine2::Translation(50, 0)}, {{0, 1, scaled}}, 640, 360, o);
  ASSERT_TRUE(r.ok() && s.ok());
  EXPECT_NEAR(Decompose(r->poses[1]).rotation_rad, th, 1e-4);
  EXPECT_LT(std::abs(Decompose(s->poses[0]).ScaleDeviation()), 0.005);
  EXPECT_LT(std::abs(Decompose(s->poses[1]).ScaleDeviation()), 0.005);
}

// A row of four frames whose edges are exact but for one that says frame 2
// turned 0.01 rad against frame 1, as a bee-pulled edge can. Without the
// rotation step prior nothing disputes it: frames 2 and 3 turn by all of
// it. With the prior the turn costs like the edge's residual for it
// (lambda_rot 1: a px at the corner like a px of an edge); the lone edge
// then stands out as the one residual and its Huber weight drops, so the
// frames hardly turn.
TEST(PoseGraph, RotationStepPriorMakesATurnBetweenFramesPay) {
  const double th = 0.01;
  const std::vector<Affine2> odometry = {Affine2::Identity(), Affine2::Translation(200, 0),
                                         Affine2::Translation(400, 0), Affine2::Translation(600, 0)};
  const Affine2 turned{std::cos(th), -std::sin(th), 200, std::sin(th), std::cos(th), 0};
  const std::vector<GraphEdge> edges = {{0, 1, Affine2::Translation(200, 0)}, {1, 2, turned},
                                        {2, 3, Affine2::Translation(200, 0)}};
  auto turn = [&](double lambda_rot) {
    GraphOptions o;
    o.lambda_rot = lambda_rot;
    auto r = SolvePoseGraph(odometry, edges, 640, 360, o);
    EXPECT_TRUE(r.ok());
    return r.ok() ? Decompose(r->poses[3]).rotation_rad : 1.0;
  };
  EXPECT_NEAR(turn(0), th, 5e-4);
  EXPECT_LT(std::abs(turn(1)), 0.5 * th);
  GraphOptions bad;
  bad.lambda_rot = -1;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("lambda_rot"), std::string::npos);
}

TEST(PoseGraph, BadInputIsAnError) {
  std::vector<Affine2> odometry(2);
  EXPECT_FALSE(SolvePoseGraph(odometry, {{0, 2, Affine2::Identity()}}, 640, 360, GraphOptions{}).ok());
  EXPECT_FALSE(SolvePoseGraph(odometry, {{1, 1, Affine2::Identity()}}, 640, 360, GraphOptions{}).ok());
  EXPECT_FALSE(SolvePoseGraph(odometry, {{0, 1, Affine2{0, 0, 0, 0, 0, 0}}}, 640, 360, GraphOptions{}).ok());
  EXPECT_FALSE(SolvePoseGraph({}, {}, 640, 360, GraphOptions{}).ok());
  GraphOptions bad;
  bad.odometry_sigma_px = 0;
  std::string why;
  EXPECT_FALSE(bad.IsValid(&why));
  EXPECT_NE(why.find("odometry_sigma_px"), std::string::npos);
  EXPECT_FALSE(SolvePoseGraph(odometry, {}, 640, 360, bad).ok());
}

}  // namespace
}  // namespace combwatch
