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

#include "sim/fixtures/register3d_views.h"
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
  bool only_pipeline = false, basin = false, truth_report = false, scan = false;
  app.add_flag("--scan", scan, "The verification score around the truth: rotation about the shared centroid x translation in x");
  app.add_flag("--truth-consensus", truth_report, "Also the verification's score at the truth (and after the fine ICP from it)");
  app.add_flag("--basin", basin, "ICP from the truth moved");
  Register3dOptions base;
  app.add_option("--verify", base.verify_candidates);
  app.add_option("--cell-fraction", base.cell_fraction);
  app.add_option("--icp-iterations", base.icp_max_iterations);
  app.add_option("--icp-final-cells", base.icp_final_cells);
  app.add_option("--inlier-cells", base.inlier_cells);
  app.add_option("--contradiction-weight", base.contradiction_weight);
  app.add_option("--icp-lambda", base.icp_trim_lambda);
  app.add_option("--cycles", base.abc.cycles);
  app.add_option("--weak-restarts", base.weak_restarts);
  app.add_option("--weak-step-cells", base.weak_step_cells);
  app.add_option("--weak-rounds", base.weak_rounds);
  app.add_option("--weak-axes", base.weak_axes);
  app.add_option("--max-sifted", base.max_sifted_points);
  app.add_option("--truncation-cells", base.truncation_cells);
  app.add_flag("--pipeline", only_pipeline, "Only the Register3d runs");
  std::string overlap_measure = "surface";
  app.add_option("--overlap-measure", overlap_measure);
  std::vector<std::string> method_names = {"abc", "ga", "icp"};
  app.add_option("--methods", method_names)->delimiter(',');
  CLI11_PARSE(app, argc, argv);
  std::vector<Method> methods_run;
  for (const auto& n : method_names) methods_run.push_back(n == "abc" ? Method::kAbc : n == "ga" ? Method::kGa : Method::kIcp);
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
  Eigen::Vector3d shared_centre = Eigen::Vector3d::Zero();
  {
    ModelIndex scene_index(scene_in_model);
    std::vector<Eigen::Vector3f> shared;
    for (const auto& p : pair->model.points) {
      size_t i; float d2;
      if (scene_index.Nearest(p, &i, &d2) && d2 < 9 * noise * noise) shared.push_back(p);
    }
    Describe("shared (model pts near scene@truth)", shared);
    for (const auto& p : shared) shared_centre += p.cast<double>();
    shared_centre /= std::max<size_t>(1, shared.size());
    // Planar point-to-plane information of the shared surface: J = [(c x n)_y / rms radius, n_x, n_z]
    // with c the point about the shared centroid; a small eigenvalue is a direction the overlap does not fix.
    ModelIndex model_index(pair->model.points);
    const auto normals = EstimateNormals(model_index, shared, 60);
    Eigen::Vector3d mean = Eigen::Vector3d::Zero();
    for (const auto& p : shared) mean += p.cast<double>();
    mean /= shared.size();
    double r2 = 0;
    for (const auto& p : shared) { const Eigen::Vector3d c = p.cast<double>() - mean; r2 += c.x() * c.x() + c.z() * c.z(); }
    const double radius = std::sqrt(r2 / shared.size());
    Eigen::Matrix3d info = Eigen::Matrix3d::Zero();
    for (size_t i = 0; i < shared.size(); ++i) {
      const Eigen::Vector3d c = shared[i].cast<double>() - mean, n = normals[i].cast<double>();
      const Eigen::Vector3d J(c.cross(n).y() / radius, n.x(), n.z());
      info += J * J.transpose();
    }
    info /= shared.size();
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix3d> eig(info);
    std::printf("shared planar information (theta*r, tx, tz), r %.3g: eigenvalues %.4f %.4f %.4f; weakest (%.2f %.2f %.2f)\n", radius,
                eig.eigenvalues()(0), eig.eigenvalues()(1), eig.eigenvalues()(2), eig.eigenvectors()(0, 0), eig.eigenvectors()(1, 0),
                eig.eigenvectors()(2, 0));
  }

  std::mt19937_64 rng(seed * 7919 + 17);
  bench3d::StartOptions so;
  for (int s = 0; s < starts; ++s) {
    const PlanarMotion start = bench3d::PerturbedMotion(*pair, so, rng);
    Register3dOptions o = base;
    o.abc.seed = o.ga.seed = seed + s;
    std::printf("start %d: dtheta %.1f deg dt (%.2f%% %.2f%%)\n", s, (start.theta_rad - pair->truth_motion.theta_rad) * 180 / kPi,
                100 * (start.tx - pair->truth_motion.tx) / pair->extent, 100 * (start.tz - pair->truth_motion.tz) / pair->extent);
    for (Method m : methods_run) {
      Register3dOptions ro = o;
      ro.method = m;
      auto rr = Register3d(pair->model, pair->scene, start, ro);
      if (!rr.ok()) continue;
      const char* name = m == Method::kAbc ? "abc" : m == Method::kGa ? "ga" : "icp";
      std::printf("  [%s] global cost %.4f a_o %zu, inlier %.4g roughness %.4g, icp xi %.2f iters %d\n", name, rr->global_cost,
                  rr->global_overlap, rr->inlier_distance, rr->roughness, rr->icp_overlap, rr->icp_iterations);
      Err(rr->global_transform, *pair, "  global");
      Err(rr->transform, *pair, "  final");
      std::printf("    verified score %.4f (inlier %.4g)\n", rr->verified_score, rr->verify_inlier_distance);
      for (size_t k = 0; k < rr->candidates.size(); ++k) {
        const auto& c = rr->candidates[k];
        double r0, t0, r1, t1;
        TransformError(c.start, pair->truth, &r0, &t0);
        TransformError(c.transform, pair->truth, &r1, &t1);
        std::printf("    cand %zu%s: search cost %.4f start %.2f deg %.2f%% -> %.2f deg %.2f%%, supported %zu contradicted %zu score %.4f\n", k,
                    static_cast<int>(k) == rr->verified_rank ? "*" : " ", c.search_cost, r0, 100 * t0 / pair->extent, r1,
                    100 * t1 / pair->extent, c.supported, c.contradicted, c.score);
      }
      if (m != Method::kIcp && truth_report) {
        // The same verification from the truth (the fine ICP, then FullConsensus).
        auto sp = SiftOverlap(pair->model, pair->scene, start, ro);
        if (sp.ok()) {
          const double cell = ro.cell_fraction * sp->extent;
          ModelIndex index(sp->model);
          const auto normals = EstimateNormals(index, index.points(), ro.normal_neighbours);
          const IcpOptions io = FineIcpOptions(ro, cell);
          Eigen::Matrix4d Rh = Eigen::Matrix4d::Identity();
          Rh.topLeftCorner<3, 3>() = sp->rectification;
          const Eigen::Matrix4d truth_r = Rh * pair->truth * Rh.transpose();
          if (scan) {
            const double inl = rr->verify_inlier_distance;
            const double reach = ro.truncation_cells * cell;
            const double s0 = FullConsensus(index, normals, sp->scene, truth_r, inl, cell, reach).score;
            std::printf("    scan: score - truth's (%.4f) x1000; rows dtheta about the shared centroid (deg), cols dx (%% extent)\n      ", s0);
            for (int dx = -6; dx <= 6; dx += 1) std::printf("%6d", dx);
            std::printf("\n");
            for (int dth = -6; dth <= 6; dth += 1) {
              std::printf("    %+3d", dth);
              for (int dx = -6; dx <= 6; dx += 1) {
                Eigen::Matrix4d about = Eigen::Matrix4d::Identity();
                const Eigen::Matrix3d Ry = Eigen::AngleAxisd(dth * kPi / 180, Eigen::Vector3d::UnitY()).toRotationMatrix();
                about.topLeftCorner<3, 3>() = Ry;
                about.topRightCorner<3, 1>() = shared_centre - Ry * shared_centre + Eigen::Vector3d(dx * 0.01 * pair->extent, 0, 0);
                const double sc = FullConsensus(index, normals, sp->scene, about * truth_r, inl, cell, reach).score;
                std::printf("%6.0f", 1000 * (sc - s0));
              }
              std::printf("\n");
            }
          }
          for (int from_icp = 0; from_icp < 2; ++from_icp) {
            const Eigen::Matrix4d T = from_icp ? Icp(index, sp->scene, truth_r, io, &normals).transform : truth_r;
            const ConsensusCount c = FullConsensus(index, normals, sp->scene, T, rr->verify_inlier_distance, cell, ro.truncation_cells * cell);
            double r1, t1;
            TransformError(Rh.transpose() * T * Rh, pair->truth, &r1, &t1);
            std::printf("    %s: %.2f deg %.2f%%, supported %zu contradicted %zu score %.4f\n", from_icp ? "truth+icp" : "truth    ", r1,
                        100 * t1 / pair->extent, c.supported, c.contradicted, c.score);
          }
        }
      }
    }
    if (only_pipeline) continue;
    auto sp = SiftOverlap(pair->model, pair->scene, start, o);
    if (basin && sp.ok()) {
      // ICP (as Register3d runs it after the search) from the truth moved by dtheta, dx, dz.
      ModelIndex index(sp->model);
      const double cell = o.cell_fraction * sp->extent;
      const IcpOptions io = FineIcpOptions(o, cell);
      for (double dth : {0.0, 3.0, -3.0})
        for (double dx : {0.0, 0.02, -0.02, 0.04})
          for (double dz : {0.0, 0.02, -0.02}) {
            const Eigen::Matrix4d off = PlanarPose(dth * kPi / 180, dx * sp->extent, dz * sp->extent).matrix();
            const Eigen::Matrix4d from = pair->truth * off;  // rectification is identity on these cases
            const IcpResult r = Icp(index, sp->scene, from, io);
            double re, te;
            TransformError(r.transform, pair->truth, &re, &te);
            std::printf("  basin dth %+.0f dx %+.2f dz %+.2f -> rot %.2f trans %.2f%% iters %d xi %.2f\n", dth, dx, dz, re,
                        100 * te / pair->extent, r.iterations, r.overlap);
          }
      continue;
    }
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
    auto back = [&](const Eigen::Matrix4d& Tr) { return Eigen::Matrix4d(Rh.inverse() * Tr * Rh); };
    // The same with point-to-plane residuals (normals from the sifted model).
    {
      ModelIndex sifted_index(sp->model);
      const auto normals = EstimateNormals(sifted_index, qm);
      GcpGrid pgrid;
      pgrid.Build(qm, go, &why, &normals);
      std::vector<float> rough;
      EstimateNormals(sifted_index, qm, 12, &rough);
      std::sort(rough.begin(), rough.end());
      const double sigma_est = rough[rough.size() / 2];
      std::printf("  roughness median %.4g (noise %.4g, cell %.4g)\n", sigma_est, noise, cell);
      for (double inl : {std::max(3 * sigma_est / cell, o.inlier_cells)}) {
        for (double trunc : {o.truncation_cells}) {
         for (double trim : {-1.0}) {
          CostOptions pco = co;
          pco.consensus = trim < 0;
          pco.contradiction_weight = o.contradiction_weight;
          pco.inlier_distance = inl * cell;
          GcpOptions pgo = go;
          pgo.max_distance = trunc * cell;
          GcpGrid g2;
          g2.Build(qm, pgo, &why, &normals);
          OverlapCost pcost(g2, qs, pco);
          FoodSource t = at_truth;
          pcost.Evaluate(&t);
          const SearchResult pf = AbcSearch(pcost, b, sd, o.abc);
          FoodSource tb = t;
          for (int k = 0; k < 6; ++k) tb.x[k] = pf.best.x[k];
          pcost.Evaluate(&tb);
          double r, tt;
          TransformError(back(PlanarPose(pf.best.x[6], pf.best.x[7], pf.best.x[8]).matrix()), pair->truth, &r, &tt);
          std::printf("  p2plane trim %.1f inl %.2f trunc %.0f: truth cost %.4f ov %zu (best box %.4f ov %zu); colony %.4f ov %zu -> rot %.2f trans %.2f%%\n",
                      trim, inl, trunc, t.cost, t.overlap, tb.cost, tb.overlap, pf.best.cost, pf.best.overlap, r, 100 * tt / pair->extent);
         }
        }
      }
      std::vector<double> res;
      const Eigen::Matrix3f Rt = truth_r.topLeftCorner<3, 3>().cast<float>();
      const Eigen::Vector3f tt = truth_r.topRightCorner<3, 1>().cast<float>();
      for (const auto& p : qs) res.push_back(pgrid.PlaneDistance(Rt * p + tt) / cell);
      std::sort(res.begin(), res.end());
      std::printf("  p2plane residual at truth (cells) q10 %.3f q25 %.3f q50 %.3f q75 %.3f\n", res[res.size() / 10], res[res.size() / 4],
                  res[res.size() / 2], res[3 * res.size() / 4]);
    }
    const Eigen::Matrix4d colony_r = PlanarPose(found.best.x[6], found.best.x[7], found.best.x[8]).matrix();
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
    for (int variant = 0; variant < 6; ++variant) {
      IcpOptions v = io;
      v.trimmed = variant % 2 == 1;
      v.point_to_plane = variant >= 2;
      v.planar = variant >= 4;
      const IcpResult rc = Icp(index, sp->scene, colony_r, v);
      const IcpResult rt = Icp(index, sp->scene, truth_r, v);
      char label[64];
      std::snprintf(label, sizeof label, "%s%s%s from colony", v.trimmed ? "trim " : "", v.point_to_plane ? "p2pl " : "p2pt ",
                    v.planar ? "planar" : "");
      Err(back(rc.transform), *pair, label);
      double xc, xt;
      const double pc = TrimmedObjective(index, sp->scene, rc.transform, 3 * cell, 0.05, 2, &xc);
      const double pt = TrimmedObjective(index, sp->scene, rt.transform, 3 * cell, 0.05, 2, &xt);
      if (variant == 5) {
        for (double k : {2.0, 3.0, 0.5 * cell / noise, cell / noise, 3 * cell / noise}) {
          size_t nc, nt; double rmc, rmt;
          ClosestPointStats(index, sp->scene, rc.transform, k * noise, &nc, &rmc);
          ClosestPointStats(index, sp->scene, rt.transform, k * noise, &nt, &rmt);
          std::printf("     within %.0f sigma: colony %zu truth %zu\n", k, nc, nt);
        }
      }
      std::printf("     xi %.2f iters %d; psi from colony %.4g (xi %.2f) from truth %.4g (xi %.2f)\n", rc.overlap, rc.iterations, pc, xc, pt, xt);
      std::snprintf(label, sizeof label, "%s%s%s from truth", v.trimmed ? "trim " : "", v.point_to_plane ? "p2pl " : "p2pt ",
                    v.planar ? "planar" : "");
      Err(back(rt.transform), *pair, label);
    }
    Err(back(from_truth.transform), *pair, "icp from truth");
    std::printf("     pairs %zu rms %.4f iters %d\n", from_truth.pairs, from_truth.rms, from_truth.iterations);
    size_t pt; double rt;
    ClosestPointStats(index, sp->scene, truth_r, cell, &pt, &rt);
    std::printf("     at truth: pairs %zu rms %.4f (within 1 cell = %.4g; noise sigma %.4g)\n", pt, rt, cell, noise);
  }
  return 0;
}
