// register3d_probe: diagnostics of the registration stages on one view pair.
// For each start: the share of the true overlap the sifting keeps, the cost at
// the truth vs at the colony's best, and where ICP goes from either.
//   register3d_probe --case NAME=FILE [--starts 5]
#include <algorithm>
#include <cstdio>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>
#include <Eigen/Eigenvalues>

#include "bench/register3d/views.h"
#include "core/register3d/register3d.h"

using namespace combwatch;
using namespace combwatch::register3d;

namespace {
constexpr double kPi = 3.14159265358979323846;

void Describe(const char* name, const std::vector<Eigen::Vector3f>& pts) {
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  Eigen::Vector3f lo = pts[0], hi = pts[0];
  for (const auto& p : pts) { mean += p.cast<double>(); lo = lo.cwiseMin(p); hi = hi.cwiseMax(p); }
  mean /= pts.size();
  Eigen::Matrix3d cov = Eigen::Matrix3d::Zero();
  for (const auto& p : pts) { const Eigen::Vector3d d = p.cast<double>() - mean; cov += d * d.transpose(); }
  cov /= pts.size();
  Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(cov);
  std::printf("%s: %zu pts lo (%.3g %.3g %.3g) hi (%.3g %.3g %.3g) sd (%.3g %.3g %.3g)\n", name, pts.size(), lo.x(), lo.y(),
              lo.z(), hi.x(), hi.y(), hi.z(), std::sqrt(eig.eigenvalues()(0)), std::sqrt(eig.eigenvalues()(1)),
              std::sqrt(eig.eigenvalues()(2)));
  for (int k = 0; k < 3; ++k)
    std::printf("   axis %d (%.3f %.3f %.3f)\n", k, eig.eigenvectors()(0, k), eig.eigenvectors()(1, k), eig.eigenvectors()(2, k));
}

void Err(const Eigen::Matrix4d& T, const bench3d::ViewPair& pair, const char* what) {
  double r, t;
  TransformError(T, pair.truth, &r, &t);
  std::printf("  %-28s rot %.2f deg trans %.2f%%\n", what, r, 100 * t / pair.extent);
}
}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"register3d_probe"};
  std::string spec;
  int starts = 5;
  uint64_t seed = 1;
  double overlap = 0.2;
  app.add_option("--case", spec)->required();
  app.add_option("--starts", starts);
  app.add_option("--seed", seed);
  app.add_option("--overlap", overlap);
  std::string overlap_measure = "surface";
  app.add_option("--overlap-measure", overlap_measure);
  CLI11_PARSE(app, argc, argv);
  const std::string file = spec.substr(spec.find('=') + 1);
  auto cloud = pointcloud::ReadPointCloud(file);
  if (!cloud.ok()) return 1;
  bench3d::ViewPairOptions vo;
  vo.seed = seed;
  vo.overlap_fraction = overlap;
  vo.overlap_measure = overlap_measure == "points" ? bench3d::OverlapMeasure::kPoints : bench3d::OverlapMeasure::kSurface;
  auto pair = bench3d::MakeViewPair(*cloud, vo);
  if (!pair.ok()) return 1;
  Describe("full", pointcloud::RemoveNonFinite(*cloud).points);
  Describe("model", pair->model.points);
  std::vector<Eigen::Vector3f> scene_in_model;
  for (const auto& p : pair->scene.points) scene_in_model.push_back((pair->truth * p.cast<double>().homogeneous()).head<3>().cast<float>());
  Describe("scene@truth", scene_in_model);
  std::printf("truth theta %.1f deg t (%.3g %.3g) extent %.3g\n", pair->truth_motion.theta_rad * 180 / kPi, pair->truth_motion.tx,
              pair->truth_motion.tz, pair->extent);
  // True overlap of the model with the scene: model points within 2 noise sigma*3 of the scene at truth.
  const double noise = vo.noise_fraction * pair->extent;
  {
    ModelIndex scene_index(scene_in_model);
    std::vector<Eigen::Vector3f> shared;
    for (const auto& p : pair->model.points) {
      size_t i; float d2;
      if (scene_index.Nearest(p, &i, &d2) && d2 < 9 * noise * noise) shared.push_back(p);
    }
    Describe("shared (model pts near scene@truth)", shared);
  }

  std::mt19937_64 rng(seed * 7919 + 17);
  bench3d::StartOptions so;
  for (int s = 0; s < starts; ++s) {
    const PlanarMotion start = bench3d::PerturbedMotion(*pair, so, rng);
    Register3dOptions o;
    o.abc.seed = seed + s;
    std::printf("start %d: dtheta %.1f deg dt (%.2f%% %.2f%%)\n", s, (start.theta_rad - pair->truth_motion.theta_rad) * 180 / kPi,
                100 * (start.tx - pair->truth_motion.tx) / pair->extent, 100 * (start.tz - pair->truth_motion.tz) / pair->extent);
    auto sp = SiftOverlap(pair->model, pair->scene, start, o);
    if (!sp.ok()) { std::printf("  sift failed\n"); continue; }
    // Truth in rectified frames.
    Eigen::Matrix4d Rh = Eigen::Matrix4d::Identity();
    Rh.topLeftCorner<3, 3>() = sp->rectification;
    const Eigen::Matrix4d truth_r = Rh * pair->truth * Rh.inverse();
    const double theta_truth_r = std::atan2(truth_r(0, 2), truth_r(2, 2));
    std::printf("  rectification angle %.2f deg; truth_r planar? y-row dev %.3g, ty %.3g\n",
                Eigen::AngleAxisd(sp->rectification).angle() * 180 / kPi, std::abs(truth_r(1, 1) - 1), truth_r(1, 3));
    // Sifting: share of true-overlap scene points kept.
    ModelIndex full_model(pair->model.points);
    size_t scene_shared = 0, kept_shared = 0;
    ModelIndex sifted_model_index(sp->model);
    for (const auto& p : sp->scene) {
      const Eigen::Vector3f q = (truth_r * p.cast<double>().homogeneous()).head<3>().cast<float>();
      size_t i; float d2;
      if (sifted_model_index.Nearest(q, &i, &d2) && d2 < 9 * noise * noise) ++kept_shared;
    }
    for (const auto& p : pair->scene.points) {
      const Eigen::Vector3f q = (pair->truth * p.cast<double>().homogeneous()).head<3>().cast<float>();
      size_t i; float d2;
      if (full_model.Nearest(q, &i, &d2) && d2 < 9 * noise * noise) ++scene_shared;
    }
    std::printf("  sifted model %zu scene %zu (of %zu, %zu); scene pts truly shared %zu (%.0f%% of scene); sifted pairs at truth %zu (%.0f%% of sifted scene)\n",
                sp->model.size(), sp->scene.size(), pair->model.size(), pair->scene.size(), scene_shared,
                100.0 * scene_shared / pair->scene.size(), kept_shared, 100.0 * kept_shared / sp->scene.size());
    // The cost at truth vs at the colony's best.
    const double extent = sp->extent, cell = o.cell_fraction * extent;
    const auto qm = VoxelDownsample(sp->model, cell), qs = VoxelDownsample(sp->scene, cell);
    GcpGrid grid;
    GcpOptions go;
    go.cell_size = cell;
    go.max_distance = o.truncation_cells * cell;
    std::string why;
    grid.Build(qm, go, &why);
    CostOptions co;
    co.inlier_distance = o.inlier_cells * cell;
    co.min_overlap = std::max<size_t>(1, static_cast<size_t>(o.min_overlap_fraction * qs.size()));
    co.sensor_range = extent;
    OverlapCost cost(grid, qs, co);
    FoodSource at_truth;
    for (int k = 0; k < 3; ++k) { at_truth.x[k] = sp->box_upper[k]; at_truth.x[3 + k] = sp->box_lower[k]; }
    at_truth.x[6] = theta_truth_r;
    at_truth.x[7] = truth_r(0, 3);
    at_truth.x[8] = truth_r(2, 3);
    cost.Evaluate(&at_truth);
    std::printf("  quantised model %zu scene %zu, a_th %zu; cost at truth (seed box) %.4f overlap %zu\n", qm.size(), qs.size(),
                co.min_overlap, at_truth.cost, at_truth.overlap);
    // Colony as in Register3d.
    const double range_box = o.box_range_fraction * extent, range_theta = o.theta_range_deg * kPi / 180;
    const double range_t = sp->translation_range;
    SearchBounds b;
    SourceVector sd;
    for (int k = 0; k < 3; ++k) {
      sd[k] = sp->box_upper[k]; sd[3 + k] = sp->box_lower[k];
      b.lower[k] = sd[k] - range_box; b.upper[k] = sd[k] + range_box;
      b.lower[3 + k] = sd[3 + k] - range_box; b.upper[3 + k] = sd[3 + k] + range_box;
    }
    sd[6] = start.theta_rad; sd[7] = sp->predicted(0, 3); sd[8] = sp->predicted(2, 3);
    b.lower[6] = sd[6] - range_theta; b.upper[6] = sd[6] + range_theta;
    for (int k = 7; k < 9; ++k) { b.lower[k] = sd[k] - range_t; b.upper[k] = sd[k] + range_t; }
    const SearchResult found = AbcSearch(cost, b, sd, o.abc);
    FoodSource truth_best_box = at_truth;
    for (int k = 0; k < 6; ++k) truth_best_box.x[k] = found.best.x[k];
    cost.Evaluate(&truth_best_box);
    std::printf("  colony best cost %.4f overlap %zu; truth with its box: cost %.4f overlap %zu\n", found.best.cost, found.best.overlap,
                truth_best_box.cost, truth_best_box.overlap);
    const Eigen::Matrix4d colony_r = PlanarPose(found.best.x[6], found.best.x[7], found.best.x[8]).matrix();
    auto back = [&](const Eigen::Matrix4d& Tr) { return Eigen::Matrix4d(Rh.inverse() * Tr * Rh); };
    Err(back(colony_r), *pair, "colony");
    // ICP from the colony and from the truth.
    ModelIndex index(sp->model);
    IcpOptions io;
    io.max_iterations = 50;
    io.max_correspondence_distance = 3 * cell;
    io.min_correspondence_distance = cell;
    const IcpResult from_colony = Icp(index, sp->scene, colony_r, io);
    const IcpResult from_truth = Icp(index, sp->scene, truth_r, io);
    Err(back(from_colony.transform), *pair, "icp from colony");
    std::printf("     pairs %zu rms %.4f iters %d\n", from_colony.pairs, from_colony.rms, from_colony.iterations);
    Err(back(from_truth.transform), *pair, "icp from truth");
    std::printf("     pairs %zu rms %.4f iters %d\n", from_truth.pairs, from_truth.rms, from_truth.iterations);
    size_t pt; double rt;
    ClosestPointStats(index, sp->scene, truth_r, cell, &pt, &rt);
    std::printf("     at truth: pairs %zu rms %.4f (within 1 cell = %.4g; noise sigma %.4g)\n", pt, rt, cell, noise);
  }
  return 0;
}
