// The reliability verdict of register3d: a clear case is reliable at any
// unit, a scene with no surface in common is an error, and scenes that leave
// the pose free (a corridor) or open to a distinct equal fit are flagged.
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "core/register3d/register3d.h"
#include "sim/fixtures/register3d_views.h"
#include "tests/tests_common.h"

namespace combwatch::register3d {
namespace {

constexpr double kPi = 3.14159265358979323846;

void AddBox(pointcloud::PointCloud* c, std::mt19937_64& rng, const float b[6], int n) {
  std::uniform_real_distribution<float> u(0, 1);
  for (int i = 0; i < n; ++i) {
    Eigen::Vector3f p(b[0] + (b[3] - b[0]) * u(rng), b[1] + (b[4] - b[1]) * u(rng), b[2] + (b[5] - b[2]) * u(rng));
    const int face = static_cast<int>(u(rng) * 5);  // one of five faces (no bottom)
    if (face == 0) p.x() = b[0]; else if (face == 1) p.x() = b[3]; else if (face == 2) p.z() = b[2];
    else if (face == 3) p.z() = b[5]; else p.y() = b[4];
    c->points.push_back(p);
  }
}

// Floor, two walls and boxes of different sizes: nothing to slide along.
pointcloud::PointCloud Room(float scale) {
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud c;
  for (int i = 0; i < 6000; ++i) c.points.emplace_back(4 * u(rng), 0, 3 * u(rng));
  for (int i = 0; i < 4000; ++i) c.points.emplace_back(4 * u(rng), 2 * u(rng), 0);
  for (int i = 0; i < 3000; ++i) c.points.emplace_back(0, 2 * u(rng), 3 * u(rng));
  const float boxes[][6] = {{1, 0, 1, 1.5f, 0.8f, 1.4f}, {2.5f, 0, 0.3f, 3.2f, 1.2f, 0.9f}, {0.4f, 0, 2, 0.9f, 0.5f, 2.8f},
                            {1.7f, 0, 1.8f, 2.0f, 1.0f, 2.1f}, {2.1f, 0, 0.5f, 2.3f, 0.4f, 1.2f}};
  for (const auto& b : boxes) AddBox(&c, rng, b, 1500);
  for (auto& p : c.points) p *= scale;
  return c;
}

// A straight corridor along x: floor and two walls, nothing across it.
pointcloud::PointCloud Corridor() {
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud c;
  for (int i = 0; i < 12000; ++i) c.points.emplace_back(12 * u(rng), 0, 2 * u(rng));
  for (int i = 0; i < 8000; ++i) c.points.emplace_back(12 * u(rng), 2.5f * u(rng), 0);
  for (int i = 0; i < 8000; ++i) c.points.emplace_back(12 * u(rng), 2.5f * u(rng), 2);
  return c;
}

// A colonnade along x: a floor and identical square pillars every metre.
// Cut along the row, a slide by one pillar fits all but the end pillars.
pointcloud::PointCloud Colonnade() {
  std::mt19937_64 rng(13);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud c;
  for (int i = 0; i < 12000; ++i) c.points.emplace_back(12 * u(rng), 0, 2 * u(rng));
  for (int k = 0; k < 12; ++k) {
    const float x0 = 0.35f + k, z0 = 0.85f;
    const float pillar[6] = {x0, 0, z0, x0 + 0.3f, 2.0f, z0 + 0.3f};
    AddBox(&c, rng, pillar, 1200);
  }
  return c;
}

Result<bench3d::ViewPair> Cut(const pointcloud::PointCloud& c, double overlap, double rotation_deg) {
  bench3d::ViewPairOptions vo;
  vo.overlap_fraction = overlap;
  vo.min_rotation_deg = vo.max_rotation_deg = rotation_deg;
  return bench3d::MakeViewPair(c, vo);
}

PlanarMotion Off(const bench3d::ViewPair& pair, double deg, double fraction) {
  PlanarMotion m = pair.truth_motion;
  m.theta_rad += deg * kPi / 180;
  m.tx += fraction * pair.extent;
  m.tz -= fraction * pair.extent;
  return m;
}

TEST(Register3dVerdict, AClearCaseIsReliableInMetresAndMillimetres) {
  for (float scale : {1.0f, 1000.0f}) {
    auto pair = Cut(Room(scale), 0.3, 45);
    ASSERT_TRUE(pair.ok()) << pair.error().message;
    Register3dOptions o;
    o.rectify = RectifyMode::kNone;
    auto r = Register3d(pair->model, pair->scene, Off(*pair, 6, 0.03), o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    double rot, trans;
    ASSERT_TRUE(bench3d::Succeeded(r->transform, *pair, &rot, &trans)) << scale << ": " << rot << " deg";
    const Reliability& v = r->reliability;
    EXPECT_TRUE(v.reliable) << "scale " << scale << ": " << v.reason;
    EXPECT_TRUE(v.reason.empty());
    EXPECT_GT(v.overlap_share, 0.1);
    EXPECT_LT(v.residual_ratio, 1.5);
    EXPECT_LT(v.slide_support, 0.8);
    EXPECT_LT(v.ambiguity, 0.9);
    // A reliable result stops the search after the rounds that always run.
    EXPECT_EQ(r->search_rounds, o.min_search_rounds);
  }
}

TEST(Register3dVerdict, NoSurfaceInCommonIsAnError) {
  // The model is a room; the scene a shelf floating in it, out of reach of
  // every surface from the prediction: no transform, an error that says so.
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud shelf;  // a box floating above every box of the room
  const float cube[6] = {1.5f, 1.3f, 1.2f, 2.5f, 1.8f, 1.8f};
  AddBox(&shelf, rng, cube, 3000);
  Register3dOptions o;
  o.rectify = RectifyMode::kNone;
  o.method = Method::kIcp;
  o.translation_range_fraction = 0.01;
  auto r = Register3d(Room(1), shelf, PlanarMotion{}, o);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("no overlap found"), std::string::npos) << r.error().message;
  // The colony may press the shelf against a box top somewhere: if it
  // returns a pose, it must not be called reliable.
  o.method = Method::kAbc;
  o.translation_range_fraction = 0.15;
  auto s = Register3d(Room(1), shelf, PlanarMotion{}, o);
  if (s.ok()) EXPECT_FALSE(s->reliability.reliable);
  else EXPECT_NE(s.error().message.find("no overlap found"), std::string::npos) << s.error().message;
}

TEST(Register3dVerdict, ACorridorIsFlaggedAsWeaklyConstrained) {
  // Cut along the corridor: any slide along it fits as well as the truth.
  auto pair = Cut(Corridor(), 0.3, 40);
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  for (Method m : {Method::kAbc, Method::kIcp}) {
    Register3dOptions o;
    o.rectify = RectifyMode::kNone;
    o.method = m;
    // One round always, a second because the first is not reliable: the
    // rule under test, at two rounds' cost rather than three.
    o.search_rounds = 2;
    o.min_search_rounds = 1;
    auto r = Register3d(pair->model, pair->scene, Off(*pair, 5, 0.03), o);
    ASSERT_TRUE(r.ok()) << r.error().message;
    const Reliability& v = r->reliability;
    EXPECT_FALSE(v.reliable);
    if (m == Method::kAbc) {
      // An unreliable result spends every round it is allowed, and the
      // report holds every round's candidates.
      EXPECT_EQ(r->search_rounds, 2);
      ASSERT_FALSE(r->candidates.empty());
      EXPECT_EQ(r->candidates.front().round, 0);
      EXPECT_EQ(r->candidates.back().round, 1);
      EXPECT_EQ(r->verified, static_cast<int>(r->candidates.size()));
      EXPECT_EQ(r->candidates[r->verified_rank].round, r->winning_round);
    } else {
      EXPECT_EQ(r->search_rounds, 1);  // nothing to search again
    }
    EXPECT_GT(v.slide_support, Register3dOptions().reliability.max_slide_support);
    EXPECT_NE(v.reason.find("weakly constrained"), std::string::npos) << v.reason;
    // The free direction is the slide along x.
    EXPECT_GT(std::abs(v.weakest_direction[1]), 0.9) << v.weakest_direction[0] << " " << v.weakest_direction[1] << " "
                                                     << v.weakest_direction[2];
  }
}

TEST(Register3dVerdict, ASymmetricColonnadeIsFlaggedAsAmbiguous) {
  // Whichever pillar the result lines up with, the pose one pillar along
  // explains the data about as well: the verdict must flag the result and
  // name the competing pose.
  auto pair = Cut(Colonnade(), 0.35, 40);
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  Register3dOptions o;
  o.rectify = RectifyMode::kNone;
  auto r = Register3d(pair->model, pair->scene, Off(*pair, 5, 0.02), o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  const Reliability& v = r->reliability;
  EXPECT_FALSE(v.reliable);
  EXPECT_NE(v.reason.find("ambiguous"), std::string::npos) << v.reason;
  EXPECT_GT(v.ambiguity, o.reliability.max_ambiguity);
  EXPECT_EQ(r->search_rounds, o.search_rounds);  // an unreliable result spends every round
}

// The command line: 0 and reliable: true for the clear case, 3 and the
// reason for the corridor (the files written all the same), 1 for no overlap.
TEST(Register3dVerdict, TheCommandExitsThreeOnAnUnreliableResult) {
  const std::filesystem::path dir = testing::TempDir("register3d_verdict");
  auto run = [&](const std::string& name, const pointcloud::PointCloud& model, const pointcloud::PointCloud& scene,
                 const PlanarMotion& m, const std::string& extra) {
    const std::filesystem::path model_file = dir / (name + "-model.ply"), scene_file = dir / (name + "-scene.ply");
    EXPECT_TRUE(pointcloud::WritePly(model_file, model, pointcloud::PlyFormat::kBinaryLittleEndian).ok());
    EXPECT_TRUE(pointcloud::WritePly(scene_file, scene, pointcloud::PlyFormat::kBinaryLittleEndian).ok());
    char motion[128];
    std::snprintf(motion, sizeof motion, "%.9g,%.9g,%.9g", m.theta_rad * 180 / kPi, m.tx, m.tz);
    return testing::RunCombwatch("register3d " + model_file.string() + " " + scene_file.string() + " --motion " + motion +
                                 " --rectify none --quiet --out " + (dir / name).string() + " " + extra);
  };
  auto report = [&](const std::string& name) {
    std::ifstream in(dir / name / "report.json");
    return nlohmann::json::parse(in, nullptr, false);
  };
  // The exit status and the files are the command's; what the verdict
  // finds on searched scenes is AClearCaseIsReliableInMetresAndMillimetres's
  // and ACorridorIsFlaggedAsWeaklyConstrained's. So one search round for
  // the clear room, and the room again from the fine ICP alone, which the
  // verdict always flags (no alternative was searched).
  auto room = Cut(Room(1), 0.3, 45);
  ASSERT_TRUE(room.ok());
  // The prediction is 6 deg and 3% + 3% of the extent (4.2%) off: within a
  // stated error of 12 deg and 8%, and beyond one of 2 deg.
  const std::string within = "12," + std::to_string(0.08 * room->extent), beyond = "2," + std::to_string(0.08 * room->extent);
  EXPECT_EQ(run("room", room->model, room->scene, Off(*room, 6, 0.03), "--search-rounds 1 --prediction-error " + within), 0);
  const nlohmann::json clear = report("room");
  EXPECT_EQ(clear.value("reliable", false), true);
  EXPECT_NEAR(clear["reliability"].value("from_prediction_deg", 0.0), 6, 1) << clear.dump(2);
  EXPECT_NEAR(clear["reliability"].value("from_prediction_distance", 0.0), 0.03 * std::sqrt(2.0) * room->extent, 0.01 * room->extent);
  EXPECT_EQ(clear["reliability"]["limits"].value("prediction_error_deg", 0.0), 12);
  EXPECT_EQ(run("room-prior", room->model, room->scene, Off(*room, 6, 0.03), "--search-rounds 1 --prediction-error " + beyond), 3);
  EXPECT_NE(report("room-prior")["reliability"].value("reason", "").find("contradicts the prediction"), std::string::npos)
      << report("room-prior").dump(2);
  EXPECT_NE(run("room-bad", room->model, room->scene, Off(*room, 6, 0.03), "--prediction-error 2"), 0);  // two numbers
  EXPECT_EQ(run("room-icp", room->model, room->scene, Off(*room, 6, 0.03), "--method icp"), 3);
  const nlohmann::json j = report("room-icp");
  ASSERT_FALSE(j.is_discarded());
  EXPECT_EQ(j.value("reliable", true), false);
  EXPECT_NE(j["reliability"].value("reason", "").find("not searched"), std::string::npos) << j.dump(2);
  EXPECT_TRUE(std::filesystem::exists(dir / "room-icp" / "transform.txt"));
  std::mt19937_64 rng(3);
  std::uniform_real_distribution<float> u(0, 1);
  pointcloud::PointCloud shelf;  // a box floating above every box of the room
  const float cube[6] = {1.5f, 1.3f, 1.2f, 2.5f, 1.8f, 1.8f};
  AddBox(&shelf, rng, cube, 3000);
  EXPECT_EQ(run("shelf", Room(1), shelf, PlanarMotion{}, "--method icp --translation-range 0.01"), 1);
  EXPECT_FALSE(std::filesystem::exists(dir / "shelf" / "transform.txt"));
}

// A z-up scan (the room stood on its z axis) turning about z: registered
// with --up z, the same as the y-up original; the translations are along x, y.
TEST(Register3dVerdict, AZUpScanRegistersAboutZ) {
  auto pair = Cut(Room(1), 0.3, 45);
  ASSERT_TRUE(pair.ok()) << pair.error().message;
  const Eigen::Matrix3d U = UpRotation(UpAxis::kZ);  // z-up -> y-up
  EXPECT_TRUE((U * Eigen::Vector3d::UnitZ()).isApprox(Eigen::Vector3d::UnitY()));
  Eigen::Matrix4d Uh = Eigen::Matrix4d::Identity();
  Uh.topLeftCorner<3, 3>() = U;
  auto to_z_up = [&](const pointcloud::PointCloud& c) {
    pointcloud::PointCloud out;
    for (const auto& p : c.points) out.points.push_back((U.transpose() * p.cast<double>()).cast<float>());
    return out;
  };
  const Eigen::Matrix4d truth = Uh.transpose() * pair->truth * Uh;
  PlanarMotion start = Off(*pair, 6, 0.03);  // y-up: about y, along (x, z)
  const Eigen::Vector3d t = U.transpose() * Eigen::Vector3d(start.tx, 0, start.tz);
  EXPECT_NEAR(t.z(), 0, 1e-9);
  start.tx = t.x();
  start.tz = t.y();
  Register3dOptions o;
  o.up = UpAxis::kZ;
  auto r = Register3d(to_z_up(pair->model), to_z_up(pair->scene), start, o);
  ASSERT_TRUE(r.ok()) << r.error().message;
  double rot, trans;
  TransformError(r->transform, truth, &rot, &trans);
  EXPECT_LT(rot, 2) << trans;
  EXPECT_LT(trans, 0.02 * pair->extent);
  EXPECT_TRUE(r->reliability.reliable) << r->reliability.reason;
  // The distance from the prediction, measured in the rectified frames, is
  // the input frames' (the prediction is 6 deg and 3% + 3% of the extent off).
  EXPECT_NEAR(r->reliability.from_prediction_deg, 6, 1);
  EXPECT_NEAR(r->reliability.from_prediction_distance, 0.03 * std::sqrt(2.0) * pair->extent, 0.01 * pair->extent);
}

TEST(Register3dVerdict, LimitsAreChecked) {
  Register3dOptions o;
  std::string why;
  o.reliability.max_residual_ratio = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("max_residual_ratio"), std::string::npos) << why;
  o = Register3dOptions();
  o.reliability.min_condition = 2;
  EXPECT_FALSE(o.IsValid(&why));
  o = Register3dOptions();
  o.search_rounds = 0;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("search_rounds"), std::string::npos) << why;
  o = Register3dOptions();
  o.min_search_rounds = o.search_rounds + 1;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("min_search_rounds"), std::string::npos) << why;
  o = Register3dOptions();
  o.max_polish = -1;
  EXPECT_FALSE(o.IsValid(&why));
  o = Register3dOptions();
  o.reliability.prediction_error_distance = -0.05;
  EXPECT_FALSE(o.IsValid(&why));
  EXPECT_NE(why.find("prediction"), std::string::npos) << why;
  o = Register3dOptions();
  o.search_rounds = o.min_search_rounds = 1;
  EXPECT_TRUE(o.IsValid(&why)) << why;
}

}  // namespace
}  // namespace combwatch::register3d
