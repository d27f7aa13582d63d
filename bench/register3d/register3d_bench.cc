// register3d_bench: success rate and time of the scant-overlap registration
// over random predicted motions, for abc, ga, icp (ours) and, when built with
// PCL, pcl::IterativeClosestPoint from the same starts on the same sifted sets.
//
//   register3d_bench --case bunny=PATH.pcd --case table=PATH.pcd [--starts 50] [--seed 1]
//
// Per case: one view pair (MakeViewPair, seed), `starts` predicted motions off
// the truth (PerturbedMotion), each method run from every one of them. Success:
// rotation error < 2 deg and translation error < 2% of the cloud's extent.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <map>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "sim/fixtures/register3d_views.h"
#include "core/pointcloud/pointcloud.h"
#include "core/register3d/register3d.h"

#ifdef COMBWATCH_HAVE_PCL
#include <pcl/point_cloud.h>
#include <pcl/point_types.h>
#include <pcl/registration/icp.h>
#endif

using namespace combwatch;

namespace {

struct Row {
  int runs = 0, successes = 0;
  std::vector<double> ms, cpu_ms, rot_err, trans_err_pct;
  std::vector<double> search_ms;  // abc, ga: the global search stage alone (wall)
};

constexpr double kDegPerRad = 180 / 3.14159265358979323846;

// This thread's CPU time: the machine is shared, so wall time overstates.
double ThreadCpuMs() {
  timespec ts;
  clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
  return ts.tv_sec * 1e3 + ts.tv_nsec * 1e-6;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

#ifdef COMBWATCH_HAVE_PCL
Result<Eigen::Matrix4d> PclIcp(const bench3d::ViewPair& pair, const register3d::PlanarMotion& start,
                               const register3d::Register3dOptions& o) {
  auto sifted = register3d::SiftOverlap(pair.model, pair.scene, start, o);
  if (!sifted.ok()) return sifted.error();
  auto to_pcl = [](const std::vector<Eigen::Vector3f>& pts) {
    pcl::PointCloud<pcl::PointXYZ>::Ptr c(new pcl::PointCloud<pcl::PointXYZ>);
    c->reserve(pts.size());
    for (const auto& p : pts) c->push_back(pcl::PointXYZ(p.x(), p.y(), p.z()));
    return c;
  };
  pcl::IterativeClosestPoint<pcl::PointXYZ, pcl::PointXYZ> icp;
  icp.setInputSource(to_pcl(sifted->scene));
  icp.setInputTarget(to_pcl(sifted->model));
  icp.setMaxCorrespondenceDistance(sifted->translation_range);  // the same capture range as our icp
  icp.setMaximumIterations(o.icp_max_iterations);
  icp.setTransformationEpsilon(1e-10);
  pcl::PointCloud<pcl::PointXYZ> aligned;
  icp.align(aligned, sifted->predicted.cast<float>());
  Eigen::Matrix4d Rh = Eigen::Matrix4d::Identity();
  Rh.topLeftCorner<3, 3>() = sifted->rectification;
  return Eigen::Matrix4d(Rh.inverse() * icp.getFinalTransformation().cast<double>() * Rh);
}
#endif

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"register3d_bench: success and time of abc, ga, icp and PCL ICP over random starts"};
  std::vector<std::string> cases;
  int starts = 50;
  uint64_t seed = 1;
  double theta_error = 15, translation_error = 0.08, overlap = 0.2;
  int ga_generations = 100, abc_cycles = 25, verify = register3d::Register3dOptions{}.verify_candidates;
  app.add_option("--case", cases, "NAME=FILE (.pcd or .ply), repeatable")->required();
  app.add_option("--starts", starts, "Random predicted motions per case")->capture_default_str();
  app.add_option("--seed", seed, "Seed of the view pair and the starts")->capture_default_str();
  app.add_option("--theta-error-deg", theta_error, "Prediction error in theta, uniform +-")->capture_default_str();
  app.add_option("--translation-error", translation_error, "Prediction error in tx and tz, uniform +- this * extent")->capture_default_str();
  app.add_option("--overlap", overlap, "Shared share of the surface (or points), |A and B| / |A or B|")->capture_default_str();
  std::string overlap_measure = "surface";
  app.add_option("--overlap-measure", overlap_measure, "What --overlap counts: surface (occupied voxels) or points")
      ->check(CLI::IsMember({"surface", "points"}))->capture_default_str();
  app.add_option("--ga-generations", ga_generations, "GA generations")->capture_default_str();
  app.add_option("--abc-cycles", abc_cycles, "ABC cycles")->capture_default_str();
  app.add_option("--verify", verify, "Candidates the fine ICP verifies (abc, ga)")->capture_default_str();
  double verify_sigmas = register3d::Register3dOptions{}.verify_inlier_sigmas;
  size_t verify_points = register3d::Register3dOptions{}.verify_points;
  app.add_option("--verify-points", verify_points, "Scene points of each candidate's ICP")->capture_default_str();
  const register3d::Register3dOptions defaults;
  double inlier_cells = defaults.inlier_cells, inlier_sigmas = defaults.inlier_sigmas;
  app.add_option("--inlier-cells", inlier_cells, "The search's inlier distance floor, cells")->capture_default_str();
  app.add_option("--inlier-sigmas", inlier_sigmas, "The search's inlier distance, roughness multiples")->capture_default_str();
  double grid_share = defaults.abc.theta_grid_share;
  app.add_option("--theta-grid-share", grid_share, "Share of the initial colony / population on a theta grid")->capture_default_str();
  double inlier_start = 1;
  app.add_option("--inlier-start-scale", inlier_start, "Graduated inlier distance of the search: first-quarter scale")->capture_default_str();
  int weak_restarts = register3d::Register3dOptions{}.weak_restarts, weak_rounds = register3d::Register3dOptions{}.weak_rounds;
  double weak_step = register3d::Register3dOptions{}.weak_step_cells;
  app.add_option("--weak-restarts", weak_restarts, "Weak-direction restarts per side (0 = off)")->capture_default_str();
  int weak_axes = register3d::Register3dOptions{}.weak_axes;
  app.add_option("--weak-axes", weak_axes, "Eigenvectors the restarts follow, weakest first")->capture_default_str();
  app.add_option("--weak-rounds", weak_rounds, "Weak-direction restart rounds")->capture_default_str();
  app.add_option("--weak-step-cells", weak_step, "Weak-direction restart step, cells (0 = truncation)")->capture_default_str();
  app.add_option("--verify-sigmas", verify_sigmas, "The verification's inlier distance in residual sigmas")->capture_default_str();
  int restart_candidates = register3d::Register3dOptions{}.restart_candidates;
  app.add_option("--restart-candidates", restart_candidates, "Verified candidates the restarts run from")->capture_default_str();
  int ga_restart_candidates = 0;
  app.add_option("--ga-restart-candidates", ga_restart_candidates,
                 "The GA's own --restart-candidates (0 = the same), to compare the methods at equal success");
  bool list_failures = false;
  app.add_flag("--list-failures", list_failures, "Print each failed start (method, start, errors) to stderr");
  std::vector<std::string> only;
  app.add_option("--methods", only, "Run only these (abc, ga, icp, icp-fine, pcl-icp)")->delimiter(',');
  CLI11_PARSE(app, argc, argv);

  // icp: plain point-to-point ICP (the paper's baseline); icp-fine: our fine stage
  // (trimmed, planar, point-to-plane) alone, both from the prediction.
  std::vector<std::string> methods = {"abc", "ga", "icp", "icp-fine"};
#ifdef COMBWATCH_HAVE_PCL
  methods.push_back("pcl-icp");
#endif
  if (!only.empty())
    methods.erase(std::remove_if(methods.begin(), methods.end(),
                                 [&](const std::string& m) { return std::find(only.begin(), only.end(), m) == only.end(); }),
                  methods.end());
  std::map<std::string, std::map<std::string, Row>> table;
  std::vector<std::string> case_names;
  for (const auto& spec : cases) {
    const auto eq = spec.find('=');
    if (eq == std::string::npos) { std::fprintf(stderr, "register3d_bench: --case wants NAME=FILE, got '%s'\n", spec.c_str()); return 2; }
    const std::string name = spec.substr(0, eq), file = spec.substr(eq + 1);
    auto cloud = pointcloud::ReadPointCloud(file);
    if (!cloud.ok()) { std::fprintf(stderr, "register3d_bench: %s\n", cloud.error().message.c_str()); return 1; }
    bench3d::ViewPairOptions vo;
    vo.seed = seed;
    vo.overlap_fraction = overlap;
    vo.overlap_measure = overlap_measure == "points" ? bench3d::OverlapMeasure::kPoints : bench3d::OverlapMeasure::kSurface;
    auto pair = bench3d::MakeViewPair(*cloud, vo);
    if (!pair.ok()) { std::fprintf(stderr, "register3d_bench: %s: %s\n", file.c_str(), pair.error().message.c_str()); return 1; }
    case_names.push_back(name);
    std::fprintf(stderr, "%s: %zu finite points read, model %zu, scene %zu, truth theta %.1f deg, extent %.4g\n", name.c_str(),
                 pointcloud::RemoveNonFinite(*cloud).size(), pair->model.size(), pair->scene.size(),
                 pair->truth_motion.theta_rad * kDegPerRad, pair->extent);
    std::mt19937_64 rng(seed * 7919 + 17);
    bench3d::StartOptions so;
    so.theta_error_deg = theta_error;
    so.translation_error_fraction = translation_error;
    for (int s = 0; s < starts; ++s) {
      const register3d::PlanarMotion start = bench3d::PerturbedMotion(*pair, so, rng);
      for (const auto& m : methods) {
        register3d::Register3dOptions o;
        o.method = m == "abc" ? register3d::Method::kAbc : m == "ga" ? register3d::Method::kGa : register3d::Method::kIcp;
        if (m == "icp" || m == "pcl-icp") o.icp_trimmed = o.icp_point_to_plane = o.icp_planar = false;
        o.abc.seed = o.ga.seed = seed + s;
        o.ga.generations = ga_generations;
        o.abc.cycles = abc_cycles;
        o.verify_candidates = verify;
        o.verify_inlier_sigmas = verify_sigmas;
        o.verify_points = verify_points;
        o.weak_restarts = weak_restarts;
        o.weak_rounds = weak_rounds;
        o.weak_axes = weak_axes;
        o.weak_step_cells = weak_step;
        o.inlier_cells = inlier_cells;
        o.abc.inlier_start_scale = o.ga.inlier_start_scale = inlier_start;
        o.abc.theta_grid_share = o.ga.theta_grid_share = grid_share;
        o.inlier_sigmas = inlier_sigmas;
        o.restart_candidates = m == "ga" && ga_restart_candidates > 0 ? ga_restart_candidates : restart_candidates;
        const auto t0 = std::chrono::steady_clock::now();
        const double cpu0 = ThreadCpuMs();
        Eigen::Matrix4d estimate;
        bool ran = true;
        if (m == "pcl-icp") {
#ifdef COMBWATCH_HAVE_PCL
          auto r = PclIcp(*pair, start, o);
          ran = r.ok();
          if (ran) estimate = *r;
#endif
        } else {
          auto r = register3d::Register3d(pair->model, pair->scene, start, o);
          ran = r.ok();
          if (ran) estimate = r->transform;
          if (ran && o.method != register3d::Method::kIcp) table[name][m].search_ms.push_back(1e3 * r->seconds.global);
        }
        const double cpu_ms = ThreadCpuMs() - cpu0;
        const double ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
        Row& row = table[name][m];
        ++row.runs;
        row.ms.push_back(ms);
        row.cpu_ms.push_back(cpu_ms);
        if (!ran) continue;
        double rot, trans;
        const bool ok = bench3d::Succeeded(estimate, *pair, &rot, &trans);
        row.successes += ok;
        if (!ok && list_failures)
          std::fprintf(stderr, "\n%s %s start %d failed: %.2f deg, %.2f%% extent (prediction off %.2f deg, x %.2f%% z %.2f%%)\n",
                       name.c_str(), m.c_str(), s, rot, 100 * trans / pair->extent,
                       (start.theta_rad - pair->truth_motion.theta_rad) * kDegPerRad,
                       100 * (start.tx - pair->truth_motion.tx) / pair->extent, 100 * (start.tz - pair->truth_motion.tz) / pair->extent);
        row.rot_err.push_back(rot);
        row.trans_err_pct.push_back(100 * trans / pair->extent);
      }
      std::fprintf(stderr, "\r%s: %d/%d starts", name.c_str(), s + 1, starts);
    }
    std::fprintf(stderr, "\n");
  }
  std::printf("| case | method | success | rate | median CPU ms | mean CPU ms | median wall ms | median search ms | median rot err (deg) | median trans err (%% extent) |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (const auto& c : case_names) {
    for (const auto& m : methods) {
      const Row& r = table[c][m];
      double mean = 0;
      for (double v : r.cpu_ms) mean += v;
      mean /= std::max<size_t>(1, r.cpu_ms.size());
      char search[32] = "-";
      if (!r.search_ms.empty()) std::snprintf(search, sizeof search, "%.1f", Median(r.search_ms));
      std::printf("| %s | %s | %d/%d | %.0f%% | %.1f | %.1f | %.1f | %s | %.2f | %.2f |\n", c.c_str(), m.c_str(), r.successes,
                  r.runs, 100.0 * r.successes / std::max(1, r.runs), Median(r.cpu_ms), mean, Median(r.ms), search,
                  Median(r.rot_err), Median(r.trans_err_pct));
    }
  }
  return 0;
}
