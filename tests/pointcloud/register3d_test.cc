// The 3D registration on a synthetic room corner (always runs) and on the real
// PCL scans (skips without them).
#include "core/register3d/register3d.h"

#include <cmath>
#include <random>

#include <gtest/gtest.h>

#include "bench/register3d/views.h"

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

TEST(Register3d, IcpRefinesANearPrediction) {
  bench3d::ViewPairOptions vo;
  vo.overlap_fraction = 0.3;
  vo.min_rotation_deg = vo.max_rotation_deg = 45;
  auto pair = bench3d::MakeViewPair(RoomCorner(1), vo);
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  PlanarMotion start = pair->truth_motion;
  start.theta_rad += 2 * kPi / 180;
  start.tx += 0.01 * pair->extent;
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
    if (truth + 2 * half_diagonal < go.max_distance) EXPECT_LE(grid, truth + 2 * half_diagonal) << i;
  }
  go.max_cells = 10;
  EXPECT_FALSE(g.Build(q, go, &why));
  EXPECT_NE(why.find("max_cells"), std::string::npos);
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

}  // namespace
}  // namespace combwatch::register3d
