// The 3D registration on a synthetic room corner (always runs) and on the real
// PCL scans (skips without them).
#include "core/register3d/register3d.h"

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <random>

#include <gtest/gtest.h>

#include "sim/fixtures/register3d_views.h"

namespace combwatch::register3d {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Floor, two walls and a few boxes: no symmetry, no plane to slide along.
pointcloud::PointCloud RoomCorner(uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud c;
  for (int i = 0; i < 6000; ++i) c.points.emplace_back(4 * u(rng), 0, 3 * u(rng));        // floor
  for (int i = 0; i < 4000; ++i) c.points.emplace_back(4 * u(rng), 2 * u(rng), 0);        // back wall
  for (int i = 0; i < 3000; ++i) c.points.emplace_back(0, 2 * u(rng), 3 * u(rng));        // side wall
  const float boxes[][6] = {{1, 0, 1, 1.5f, 0.8f, 1.4f},       {2.5f, 0, 0.3f, 3.2f, 1.2f, 0.9f}, {0.4f, 0, 2, 0.9f, 0.5f, 2.8f},
                            {1.7f, 0, 1.8f, 2.0f, 1.0f, 2.1f}, {2.1f, 0, 0.5f, 2.3f, 0.4f, 1.2f}};
  for (const auto& b : boxes) {
    for (int i = 0; i < 1500; ++i) {
      Eigen::Vector3f p(b[0] + (b[3] - b[0]) * u(rng), b[1] + (b[4] - b[1]) * u(rng), b[2] + (b[5] - b[2]) * u(rng));
      const int face = static_cast<int>(u(rng) * 5);  // snap to one of five faces (no bottom)
      if (face == 0) p.x() = b[0]; else if (face == 1) p.x() = b[3]; else if (face == 2) p.z() = b[2];
      else if (face == 3) p.z() = b[5]; else p.y() = b[4];
      c.points.push_back(p);
    }
  }
  return c;
}

// The room corner cut into two views sharing 30%, 45 degrees apart, and a
// predicted motion off the truth by `theta_off_deg` and `tx_off` x extent.
struct CornerCase {
  bench3d::ViewPair pair;
  PlanarMotion start;
};

Result<CornerCase> RoomCornerCase(double theta_off_deg, double tx_off) {
  bench3d::ViewPairOptions vo;
  vo.overlap_fraction = 0.3;
  vo.min_rotation_deg = vo.max_rotation_deg = 45;
  auto pair = bench3d::MakeViewPair(RoomCorner(1), vo);
  if (!pair.ok()) return pair.error();
  CornerCase c{std::move(*pair), {}};
  c.start = c.pair.truth_motion;
  c.start.theta_rad += theta_off_deg * kPi / 180;
  c.start.tx += tx_off * c.pair.extent;
  return c;
}

TEST(Register3d, IcpRefinesANearPrediction) {
  auto corner = RoomCornerCase(2, 0.01);
  ASSERT_TRUE(corner.ok()) << corner.error().message;
  const bench3d::ViewPair* pair = &corner->pair;
  const PlanarMotion start = corner->start;
  Register3dOptions o;
  o.method = Method::kIcp;
  o.rectify = RectifyMode::kNone;
  auto r = Register3d(pair->model, pair->scene, start, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  double rot, trans;
  EXPECT_TRUE(bench3d::Succeeded(r->transform, *pair, &rot, &trans)) << rot << " deg, " << trans << " of extent " << pair->extent;
  EXPECT_GT(r->overlap, 100u);
  EXPECT_GT(r->icp_iterations, 0);
}

TEST(Register3d, RejectsBadOptionsAndApartClouds) {
  Register3dOptions o;
  std::string why;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.cell_fraction = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("cell_fraction"), std::string::npos);
  o = Register3dOptions();
  o.abc.population = 3;
  EXPECT_FALSE(o.IsValid(&why));
  pointcloud::PointCloud a = RoomCorner(2), b = RoomCorner(3);
  auto r = Register3d(a, b, PlanarMotion{0, 1000, 1000}, Register3dOptions());
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("no overlap"), std::string::npos) << r.error().message;
  pointcloud::PointCloud tiny;
  tiny.points.resize(3, Eigen::Vector3f::Zero());
  EXPECT_FALSE(Register3d(tiny, b, PlanarMotion{}, Register3dOptions()).ok());
}

TEST(Register3d, GcpGridIsTheClosestPointWithinACell) {
  pointcloud::PointCloud c = RoomCorner(4);
  const auto q = VoxelDownsample(c.points, 0.05);
  EXPECT_LT(q.size(), c.size());
  GcpGrid g;
  GcpOptions go;
  go.cell_size = 0.05;
  go.max_distance = 0.15;
  std::string why;
  ASSERT_TRUE(g.Build(q, go, &why)) << why;
  ModelIndex exact(q);
  std::mt19937_64 rng(5);
  std::uniform_real_distribution<float> u(-0.5f, 4.5f);
  const double half_diagonal = 0.05 * std::sqrt(3.0) / 2;
  for (int i = 0; i < 2000; ++i) {
    const Eigen::Vector3f p(u(rng), u(rng) * 0.5f, u(rng));
    size_t idx;
    float d2;
    ASSERT_TRUE(exact.Nearest(p, &idx, &d2));
    const double truth = std::min<double>(std::sqrt(d2), go.max_distance);
    const double grid = g.Closest(p);
    EXPECT_GE(grid + 1e-6, truth);
    if (truth + 2 * half_diagonal < go.max_distance) {
      EXPECT_LE(grid, truth + 2 * half_diagonal) << i;
    }
  }
  go.max_cells = 10;
  EXPECT_FALSE(g.Build(q, go, &why));
  EXPECT_NE(why.find("max_cells"), std::string::npos);
}

// The bounded query prunes the k-d tree at the bound, and within the bound
// finds what the unbounded query finds: the same point (ties included), the
// bound inclusive.
TEST(Register3d, BoundedNearestIsTheNearestWithinTheBound) {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  std::vector<Eigen::Vector3f> model;
  for (int i = 0; i < 3000; ++i) model.emplace_back(u(rng), u(rng), u(rng));
  // Duplicates: ties the two queries must break alike.
  for (int i = 0; i < 200; ++i) model.push_back(model[size_t(i)]);
  const ModelIndex index(model);
  std::uniform_real_distribution<float> q(-0.5f, 1.5f);
  int within = 0, beyond = 0;
  for (float bound : {0.01f, 0.05f, 0.3f}) {
    const float bound2 = bound * bound;
    for (int i = 0; i < 2000; ++i) {
      const Eigen::Vector3f p(q(rng), q(rng), q(rng));
      size_t all_idx, idx;
      float all_d2, d2;
      ASSERT_TRUE(index.Nearest(p, &all_idx, &all_d2));
      const bool found = index.Nearest(p, &idx, &d2, bound2);
      ASSERT_EQ(found, all_d2 <= bound2) << "bound " << bound << " query " << i;
      if (found) {
        ++within;
        EXPECT_EQ(idx, all_idx);
        EXPECT_EQ(d2, all_d2);
      } else {
        ++beyond;
      }
      // Exactly at the bound: inclusive.
      ASSERT_TRUE(index.Nearest(p, &idx, &d2, all_d2));
      EXPECT_EQ(idx, all_idx);
    }
  }
  EXPECT_GT(within, 500);
  EXPECT_GT(beyond, 500);
  size_t idx;
  float d2;
  EXPECT_FALSE(index.Nearest(Eigen::Vector3f(5, 5, 5), &idx, &d2, 1.0f));
  EXPECT_FALSE(ModelIndex({}).Nearest(Eigen::Vector3f::Zero(), &idx, &d2));
}

TEST(Register3d, LevellingRotationUndoesASensorTilt) {
  // A tall column: its longest principal axis is y.
  std::mt19937_64 rng(6);
  std::uniform_real_distribution<float> u(-1, 1);
  std::vector<Eigen::Vector3f> column;
  for (int i = 0; i < 5000; ++i) column.emplace_back(u(rng), 4 * u(rng), 0.7f * u(rng));
  const Eigen::Matrix3f tilt = Eigen::AngleAxisf(0.1f, Eigen::Vector3f::UnitX()).toRotationMatrix();
  std::vector<Eigen::Vector3f> tilted;
  for (const auto& p : column) tilted.push_back(tilt * p);
  const Eigen::Matrix3d R = LevellingRotation(tilted, 10);
  // R levels the tilted vertical: R * (tilt * y) = y.
  EXPECT_LT((R * tilt.cast<double>() * Eigen::Vector3d::UnitY() - Eigen::Vector3d::UnitY()).norm(), 0.02);
  EXPECT_TRUE(LevellingRotation(tilted, 2).isIdentity());  // more tilt than allowed: left alone
}

TEST(Register3d, GcpResidualSplitsAlongAndAcrossTheNormal) {
  // A flat patch y = 0 with normals +y: a point above it is off along the
  // normal; a point on its plane past the edge is off only across it.
  std::vector<Eigen::Vector3f> plane, normals;
  for (int i = 0; i < 20; ++i)
    for (int k = 0; k < 20; ++k) {
      plane.emplace_back(0.05f * i, 0, 0.05f * k);
      normals.emplace_back(0, 1, 0);
    }
  GcpGrid g;
  GcpOptions go;
  go.cell_size = 0.05;
  go.max_distance = 0.15;
  std::string why;
  ASSERT_TRUE(g.Build(plane, go, &why, &normals)) << why;
  float along, across;
  ASSERT_TRUE(g.Residual(Eigen::Vector3f(0.52f, 0.03f, 0.48f), &along, &across));
  EXPECT_NEAR(along, 0.03, 1e-4);
  EXPECT_LT(across, 0.05);  // within a cell of the stored point
  ASSERT_TRUE(g.Residual(Eigen::Vector3f(1.07f, 0.0f, 0.5f), &along, &across));  // 0.12 past the edge x = 0.95
  EXPECT_NEAR(along, 0, 1e-4);
  EXPECT_GT(across, 0.05);
  EXPECT_FALSE(g.Residual(Eigen::Vector3f(0.5f, 0.3f, 0.5f), &along, &across));  // out of reach
  EXPECT_DOUBLE_EQ(g.PlaneDistance(Eigen::Vector3f(0.5f, 0.3f, 0.5f)), go.max_distance);
}

TEST(Register3d, NormalsAndRoughnessOfANoisyPlane) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  std::normal_distribution<float> noise(0, 0.01f);
  std::vector<Eigen::Vector3f> pts;
  for (int i = 0; i < 4000; ++i) pts.emplace_back(u(rng), noise(rng), u(rng));
  ModelIndex index(pts);
  std::vector<float> roughness;
  const std::vector<Eigen::Vector3f> at = {{0.5f, 0, 0.5f}, {0.2f, 0, 0.7f}};
  const auto normals = EstimateNormals(index, at, 30, &roughness);
  for (size_t i = 0; i < at.size(); ++i) {
    EXPECT_GT(std::abs(normals[i].y()), 0.98f) << i;
    EXPECT_GT(roughness[i], 0.005f);  // about the noise sigma 0.01
    EXPECT_LT(roughness[i], 0.015f);
  }
}

// The real cuts: python3-pcl's scans, fetched at configure time (skip without them).
std::filesystem::path PclScan(const char* name) { return std::filesystem::path(COMBWATCH_BINARY_DIR "/testdata/pcl") / name; }

Result<bench3d::ViewPair> RealCut(const char* name) {
  auto cloud = pointcloud::ReadPointCloud(PclScan(name));
  if (!cloud.ok()) return cloud.error();
  return bench3d::MakeViewPair(*cloud, bench3d::ViewPairOptions());  // 20% of the surface shared, seed 1
}

// The fine stage's minimum is the truth on both cuts: from the truth, the
// trimmed planar point-to-plane ICP stays within 0.5 deg / 0.5% of the extent
// (measured 0.02-0.4%; plain point-to-point ICP drifts 2-19 deg from there).
TEST(Register3d, FullConsensusSupportsTheFitAndContradictsAnOffset) {
  // A flat model patch (y = 0) and a scene sampling it: at the identity every
  // scene point is supported; lifted along the normal past the inlier distance
  // (within reach) every one is contradicted; moved past the model's edge
  // along its plane, none carries evidence.
  std::vector<Eigen::Vector3f> model, scene;
  for (int i = 0; i < 40; ++i)
    for (int j = 0; j < 40; ++j) model.emplace_back(i * 0.025f, 0.f, j * 0.025f);
  for (int i = 0; i < 20; ++i)
    for (int j = 0; j < 20; ++j) scene.emplace_back(0.2f + i * 0.025f + 0.0125f, 0.f, 0.2f + j * 0.025f + 0.0125f);
  ModelIndex index(model);
  const auto normals = EstimateNormals(index, index.points());
  const double inlier = 0.01, cell = 0.05, reach = 0.15;
  const ConsensusCount fit = FullConsensus(index, normals, scene, Eigen::Matrix4d::Identity(), inlier, cell, reach);
  EXPECT_EQ(fit.supported, scene.size());
  EXPECT_EQ(fit.contradicted, 0u);
  EXPECT_DOUBLE_EQ(fit.score, -1.0);
  Eigen::Matrix4d lift = Eigen::Matrix4d::Identity();
  lift(1, 3) = 0.05;
  const ConsensusCount off = FullConsensus(index, normals, scene, lift, inlier, cell, reach);
  EXPECT_EQ(off.contradicted, scene.size());
  EXPECT_EQ(off.supported, 0u);
  Eigen::Matrix4d slide = Eigen::Matrix4d::Identity();
  slide(0, 3) = 2.0;
  const ConsensusCount past = FullConsensus(index, normals, scene, slide, inlier, cell, reach);
  EXPECT_EQ(past.supported + past.contradicted, 0u);
}

TEST(Register3d, VerificationReportsItsCandidates) {
  // With verification on, the report lists the distinct candidates, the
  // winner's score is the lowest; 1 candidate turns it off; 0 is invalid.
  auto corner = RoomCornerCase(4, 0.03);
  ASSERT_TRUE(corner.ok()) << corner.error().message;
  const bench3d::ViewPair* pair = &corner->pair;
  const PlanarMotion start = corner->start;
  Register3dOptions o;
  o.rectify = RectifyMode::kNone;
  auto r = Register3d(pair->model, pair->scene, start, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->verified, static_cast<int>(r->candidates.size()));
  ASSERT_GE(r->candidates.size(), 2u);
  for (const auto& c : r->candidates) EXPECT_GE(c.score, r->verified_score);
  EXPECT_DOUBLE_EQ(r->candidates[r->verified_rank].score, r->verified_score);
  EXPECT_GT(r->weak_tried, 0);
  EXPECT_LE(r->restart_score, r->verified_score);
  EXPECT_GT(r->verify_inlier_distance, 0);
  double rot, trans;
  EXPECT_TRUE(bench3d::Succeeded(r->transform, *pair, &rot, &trans)) << rot << " deg, " << trans << " of extent " << pair->extent;
  o.verify_candidates = 1;
  auto one = Register3d(pair->model, pair->scene, start, o);
  ASSERT_TRUE(one.ok());
  EXPECT_EQ(one->verified, one->search_rounds);  // one start per round
  EXPECT_TRUE(one->candidates.empty());
  o.verify_candidates = 0;
  EXPECT_FALSE(Register3d(pair->model, pair->scene, start, o).ok());
}

TEST(Register3d, FineIcpKeepsTheTruthOnTheRealCuts) {
  for (const char* name : {"bun0.pcd", "table_scene_mug_stereo_textured.pcd"}) {
    if (!std::filesystem::exists(PclScan(name))) GTEST_SKIP() << PclScan(name) << " not fetched (configure offline)";
    auto pair = RealCut(name);
    ASSERT_TRUE(pair.ok()) << pair.error().message;
    Register3dOptions o;
    auto sp = SiftOverlap(pair->model, pair->scene, pair->truth_motion, o);
    ASSERT_TRUE(sp.ok()) << sp.error().message;
    ASSERT_TRUE(sp->rectification.isIdentity()) << name;  // the truth below is in the input frames
    ModelIndex index(sp->model);
    const double cell = o.cell_fraction * sp->extent;
    const IcpOptions io = FineIcpOptions(o, cell);
    const IcpResult r = Icp(index, sp->scene, pair->truth, io);
    double rot, trans;
    TransformError(r.transform, pair->truth, &rot, &trans);
    EXPECT_LT(rot, 0.5) << name;
    EXPECT_LT(trans, 0.005 * pair->extent) << name;
    EXPECT_GT(r.overlap, 0.3) << name;  // the trimmed share found: the cut shares about half the sifted scene
    EXPECT_LT(r.overlap, 0.8) << name;
  }
}

// The colony on the bun0 cut, from the benchmark's first five starts (50-start
// rate 68%, docs/register3d.md): at least three recover the truth within the
// issue's tolerances (2 deg, 2% of the extent); four do at this commit. The
// table cut is left to the benchmark (32%).
TEST(Register3d, ColonyRecoversTheBunnyCut) {
  if (!std::filesystem::exists(PclScan("bun0.pcd"))) GTEST_SKIP() << PclScan("bun0.pcd") << " not fetched (configure offline)";
  auto pair = RealCut("bun0.pcd");
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  std::mt19937_64 rng(1 * 7919 + 17);  // register3d_bench's starts for --seed 1
  int colony = 0;
  for (int s = 0; s < 5; ++s) {
    const PlanarMotion start = bench3d::PerturbedMotion(*pair, bench3d::StartOptions(), rng);
    Register3dOptions o;
    o.abc.seed = 1 + s;
    auto r = Register3d(pair->model, pair->scene, start, o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    double rot, trans;
    const bool ok = bench3d::Succeeded(r->transform, *pair, &rot, &trans);
    colony += ok;
    if (ok) {
      EXPECT_GT(r->global_overlap, 0u);
      EXPECT_GT(r->inlier_distance, 0);
    }
    std::printf("start %d: rot %.2f deg, trans %.2f%% of extent\n", s, rot, 100 * trans / pair->extent);
  }
  EXPECT_GE(colony, 3);
}

}  // namespace
}  // namespace combwatch::register3d
