// register3d_bench: success rate and time of the scant-overlap registration
// over random predicted motions, for abc, ga, icp (ours) and, when built with
// PCL, pcl::IterativeClosestPoint from the same starts on the same sifted sets.
//
//   register3d_bench --case bunny=PATH.pcd --case table=PATH.pcd [--starts 50] [--seed 1]
//   register3d_bench --scan NAME:SENSOR=FILE ... [--cases 6] [--threads 2] [--tsv FILE]   (the corpus)
//
// Per case: one view pair (MakeViewPair, seed), `starts` predicted motions off
// the truth (PerturbedMotion), each method run from every one of them. Success:
// rotation error < 2 deg and translation error < 2% of the cloud's extent.
#include <algorithm>
#include <atomic>
#include <chrono>
#include <cstdio>
#include <ctime>
#include <filesystem>
#include <map>
#include <string>
#include <thread>
#include <vector>

#include <CLI/CLI.hpp>

#include "sim/fixtures/register3d_corpus.h"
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
  int wrong_unflagged = 0, right_flagged = 0;  // against the verdict (pcl-icp: every wrong result is unflagged)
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


// The knobs of the experiments in docs/register3d.md, one per option.
struct Settings {
  int ga_generations = 100, abc_cycles = 25;
  register3d::Register3dOptions defaults;
  int ga_restart_candidates = 0;
  double inlier_start = 1;
  double prediction_error_fraction = 0;  // --prediction-error's translation, of each case's extent
};

register3d::Register3dOptions OptionsFor(const std::string& m, const Settings& st, uint64_t run_seed) {
  register3d::Register3dOptions o = st.defaults;
  o.method = m == "abc" ? register3d::Method::kAbc : m == "ga" ? register3d::Method::kGa : register3d::Method::kIcp;
  if (m == "icp" || m == "pcl-icp") o.icp_trimmed = o.icp_point_to_plane = o.icp_planar = false;
  o.abc.seed = o.ga.seed = run_seed;
  o.ga.generations = st.ga_generations;
  o.abc.cycles = st.abc_cycles;
  o.abc.inlier_start_scale = o.ga.inlier_start_scale = st.inlier_start;
  o.abc.theta_grid_share = o.ga.theta_grid_share = st.defaults.abc.theta_grid_share;
  if (m == "ga" && st.ga_restart_candidates > 0) o.restart_candidates = st.ga_restart_candidates;
  return o;
}

// One method from one start: the estimate (or the error), the verdict, the times.
struct Outcome {
  bool ran = false;
  std::string error;
  Eigen::Matrix4d estimate = Eigen::Matrix4d::Identity();
  bool has_verdict = false;  // pcl-icp has none
  register3d::Reliability verdict;
  bool rectified = false;  // the levelling rotation was not the identity
  double cpu_ms = 0, ms = 0, search_ms = -1;
  int rounds = 0;  // search rounds run (0: pcl-icp, or an error)
};

Outcome RunMethod(const std::string& m, const bench3d::ViewPair& pair, const register3d::PlanarMotion& start,
                  const register3d::Register3dOptions& o) {
  Outcome out;
  const auto t0 = std::chrono::steady_clock::now();
  const double cpu0 = ThreadCpuMs();
  if (m == "pcl-icp") {
#ifdef COMBWATCH_HAVE_PCL
    auto r = PclIcp(pair, start, o);
    out.ran = r.ok();
    if (out.ran) out.estimate = *r; else out.error = r.error().message;
#endif
  } else {
    auto r = register3d::Register3d(pair.model, pair.scene, start, o);
    out.ran = r.ok();
    if (out.ran) {
      out.estimate = r->transform;
      out.has_verdict = true;
      out.verdict = r->reliability;
      out.rectified = !r->rectification.isIdentity();
      if (o.method != register3d::Method::kIcp) out.search_ms = 1e3 * r->seconds.global;
      out.rounds = r->search_rounds;
    } else {
      out.error = r.error().message;
    }
  }
  out.cpu_ms = ThreadCpuMs() - cpu0;
  out.ms = std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  return out;
}



// The corpus mode (--scan): every case of every scan, one prediction each;
// per case and per method whether the result is right, and whether it was
// flagged (reliable: false, or an error: no transform given).
struct CaseRow {
  std::string scan, sensor;
  bench3d::CorpusCase c;
  std::map<std::string, Outcome> runs;
};

enum class Verdict { kSolved, kSolvedFlagged, kWrongFlagged, kWrongUnflagged };
Verdict Classify(const Outcome& r, const bench3d::ViewPair& pair, double* rot, double* trans) {
  *rot = *trans = -1;
  if (!r.ran) return Verdict::kWrongFlagged;  // an error is a flag: no transform given
  const bool right = bench3d::Succeeded(r.estimate, pair, rot, trans);
  const bool flagged = r.has_verdict && !r.verdict.reliable;
  return right ? (flagged ? Verdict::kSolvedFlagged : Verdict::kSolved) : (flagged ? Verdict::kWrongFlagged : Verdict::kWrongUnflagged);
}

int RunCorpus(const std::vector<std::string>& scans, const std::vector<std::string>& methods, const Settings& st,
              const bench3d::CorpusOptions& co, int threads, const std::string& tsv_path, const std::string& only_case,
              const std::string& dump_dir) {
  std::vector<CaseRow> rows;
  for (const auto& spec : scans) {
    const auto colon = spec.find(':'), eq = spec.find('=');
    if (colon == std::string::npos || eq == std::string::npos || colon > eq) {
      std::fprintf(stderr, "register3d_bench: --scan wants NAME:SENSOR=FILE, got '%s'\n", spec.c_str());
      return 2;
    }
    const std::string name = spec.substr(0, colon), sensor = spec.substr(colon + 1, eq - colon - 1), file = spec.substr(eq + 1);
    auto cloud = pointcloud::ReadPointCloud(file);
    if (!cloud.ok()) { std::fprintf(stderr, "register3d_bench: %s\n", cloud.error().message.c_str()); return 1; }
    auto cases = bench3d::CutCorpusCases(*cloud, name, co);
    if (!cases.ok()) { std::fprintf(stderr, "register3d_bench: %s\n", cases.error().message.c_str()); return 1; }
    std::fprintf(stderr, "%s (%s): %zu finite points, %zu cases\n", name.c_str(), sensor.c_str(),
                 pointcloud::RemoveNonFinite(*cloud).size(), cases->size());
    for (auto& c : *cases)
      if (only_case.empty() || c.name == only_case) rows.push_back({name, sensor, std::move(c), {}});
  }
  if (!dump_dir.empty()) {
    // Each case as `combwatch register3d` takes it: DIR/SCAN-K/{model,scene}.ply and the command.
    for (const CaseRow& row : rows) {
      std::string id = row.c.name;
      std::replace(id.begin(), id.end(), '/', '-');
      const std::filesystem::path dir = std::filesystem::path(dump_dir) / id;
      std::filesystem::create_directories(dir);
      for (const auto& [file, cloud] : {std::pair{"model.ply", &row.c.pair.model}, std::pair{"scene.ply", &row.c.pair.scene}})
        if (Status s = pointcloud::WritePly(dir / file, *cloud, pointcloud::PlyFormat::kBinaryLittleEndian); !s.ok()) {
          std::fprintf(stderr, "register3d_bench: %s\n", s.error().message.c_str());
          return 1;
        }
      FILE* f = std::fopen((dir / "command.txt").c_str(), "w");
      if (!f) { std::fprintf(stderr, "register3d_bench: cannot write %s\n", (dir / "command.txt").c_str()); return 1; }
      std::fprintf(f, "combwatch register3d model.ply scene.ply --motion %.9g,%.9g,%.9g --out out\n# truth: %.9g,%.9g,%.9g\n",
                   row.c.start.theta_rad * kDegPerRad, row.c.start.tx, row.c.start.tz, row.c.pair.truth_motion.theta_rad * kDegPerRad,
                   row.c.pair.truth_motion.tx, row.c.pair.truth_motion.tz);
      std::fclose(f);
    }
  }
  std::atomic<size_t> next{0}, done{0};
  auto work = [&] {
    for (size_t k; (k = next++) < rows.size();) {
      CaseRow& row = rows[k];
      for (const auto& m : methods) {
        register3d::Register3dOptions o = OptionsFor(m, st, co.seed + row.c.index);
        o.reliability.prediction_error_distance = st.prediction_error_fraction * row.c.pair.extent;
        row.runs[m] = RunMethod(m, row.c.pair, row.c.start, o);
      }
      std::fprintf(stderr, "\r%zu/%zu cases", ++done, rows.size());
    }
  };
  std::vector<std::thread> pool;
  for (int t = 0; t < std::max(1, threads); ++t) pool.emplace_back(work);
  for (auto& t : pool) t.join();
  std::fprintf(stderr, "\n");

  FILE* tsv = tsv_path.empty() ? nullptr : std::fopen(tsv_path.c_str(), "w");
  if (!tsv_path.empty() && !tsv) { std::fprintf(stderr, "register3d_bench: cannot write %s\n", tsv_path.c_str()); return 1; }
  if (tsv)
    std::fprintf(tsv, "case\tsensor\toverlap\tcut\ttruth_deg\tpred_off_deg\tpred_off_pct\tmethod\trot_err_deg\ttrans_err_pct\tright\t"
                      "reliable\toverlap_share\tresidual_ratio\tambiguity\tcondition\tslide_support\trectified\tcpu_ms\trounds\treason\t"
                      "from_prediction_deg\tfrom_prediction_pct\n");
  static const char* kVerdict[] = {"solved", "solved, flagged", "wrong, flagged", "WRONG, UNFLAGGED"};
  std::printf("| case | sensor | overlap | cut | pred. off (deg, %% ext.) | method | rot err (deg) | trans err (%% ext.) | "
              "outcome | overlap share | residual | ambiguity | condition | slide support | CPU ms |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  struct Tally { int cases = 0, counts[4] = {0, 0, 0, 0}; std::vector<double> cpu, search; };
  std::map<std::string, std::map<std::string, Tally>> by;  // method -> sensor ("all" too)
  for (const CaseRow& row : rows) {
    const bench3d::ViewPair& pair = row.c.pair;
    const double off_deg = (row.c.start.theta_rad - pair.truth_motion.theta_rad) * kDegPerRad;
    const double off_pct = 100 * std::hypot(row.c.start.tx - pair.truth_motion.tx, row.c.start.tz - pair.truth_motion.tz) / pair.extent;
    for (const auto& m : methods) {
      const Outcome& r = row.runs.at(m);
      double rot, trans;
      const Verdict v = Classify(r, pair, &rot, &trans);
      for (const std::string& key : {row.sensor, std::string("all")}) {
        Tally& t = by[m][key];
        ++t.cases;
        ++t.counts[static_cast<int>(v)];
        t.cpu.push_back(r.cpu_ms);
        if (r.search_ms >= 0) t.search.push_back(r.search_ms);
      }
      const register3d::Reliability& e = r.verdict;
      const std::string outcome = r.ran ? kVerdict[static_cast<int>(v)] : "error (flagged)";
      if (r.ran && r.has_verdict)
        std::printf("| %s | %s | %.0f%% | %s | %.1f, %.1f | %s | %.2f | %.2f | %s | %.3f | %.2f | %.2f | %.3f | %.2f | %.0f |\n",
                    row.c.name.c_str(), row.sensor.c_str(), 100 * row.c.overlap, row.c.cut.c_str(), off_deg, off_pct, m.c_str(), rot,
                    100 * trans / pair.extent, outcome.c_str(), e.overlap_share, e.residual_ratio, e.ambiguity, e.condition,
                    e.slide_support, r.cpu_ms);
      else
        std::printf("| %s | %s | %.0f%% | %s | %.1f, %.1f | %s | %.2f | %.2f | %s | - | - | - | - | %.0f |\n", row.c.name.c_str(),
                    row.sensor.c_str(), 100 * row.c.overlap, row.c.cut.c_str(), off_deg, off_pct, m.c_str(), rot,
                    trans < 0 ? -1 : 100 * trans / pair.extent, outcome.c_str(), r.cpu_ms);
      // How far the result lies from the prediction, as the verdict measured
      // it (-1 without a verdict: an error, pcl-icp).
      const bool judged = r.ran && r.has_verdict;
      const double from_deg = judged ? e.from_prediction_deg : -1,
                   from_pct = judged ? 100 * e.from_prediction_distance / pair.extent : -1;
      if (tsv)
        std::fprintf(tsv, "%s\t%s\t%.3f\t%s\t%.2f\t%.2f\t%.2f\t%s\t%.3f\t%.3f\t%d\t%d\t%.4f\t%.3f\t%.3f\t%.4f\t%.3f\t%d\t%.1f\t%d\t%s\t%.3f\t%.3f\n", row.c.name.c_str(),
                     row.sensor.c_str(), row.c.overlap, row.c.cut.c_str(), pair.truth_motion.theta_rad * kDegPerRad, off_deg, off_pct,
                     m.c_str(), rot, trans < 0 ? -1 : 100 * trans / pair.extent,
                     v == Verdict::kSolved || v == Verdict::kSolvedFlagged, r.ran && (!r.has_verdict || e.reliable), e.overlap_share,
                     e.residual_ratio, e.ambiguity, e.condition, e.slide_support, r.rectified, r.cpu_ms, r.rounds,
                     r.ran ? e.reason.c_str() : r.error.c_str(), from_deg, from_pct);
    }
  }
  if (tsv) std::fclose(tsv);
  std::printf("\n| method | sensor | cases | solved | solved, unflagged | solved, flagged | wrong, flagged | wrong, unflagged | median CPU ms | median search ms |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (const auto& m : methods) {
    for (const auto& [sensor, t] : by[m]) {
      const int solved = t.counts[0] + t.counts[1];
      char search[32] = "-";
      if (!t.search.empty()) std::snprintf(search, sizeof search, "%.1f", Median(t.search));
      std::printf("| %s | %s | %d | %d (%.0f%%) | %d | %d | %d | %d | %.0f | %s |\n", m.c_str(), sensor.c_str(), t.cases, solved,
                  100.0 * solved / std::max(1, t.cases), t.counts[0], t.counts[1], t.counts[2], t.counts[3], Median(t.cpu), search);
    }
  }
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"register3d_bench: success and time of abc, ga, icp and PCL ICP over random starts, or over the real-scan corpus"};
  std::vector<std::string> cases, scans;
  int starts = 50, threads = 1;
  uint64_t seed = 1;
  double theta_error = 15, translation_error = 0.08, overlap = 0.2;
  Settings st;
  register3d::Register3dOptions& d = st.defaults;
  app.add_option("--case", cases, "NAME=FILE (.pcd or .ply), repeatable: one cut, --starts predictions");
  app.add_option("--scan", scans, "NAME:SENSOR=FILE, repeatable: the corpus mode, --cases cuts of each scan, one prediction each");
  bench3d::CorpusOptions co;
  app.add_option("--cases", co.cases, "Corpus cases per scan")->capture_default_str();
  app.add_option("--threads", threads, "Corpus cases run in parallel (CPU times are per thread)")->capture_default_str();
  std::string tsv, only_case, dump_dir;
  app.add_option("--tsv", tsv, "Also write every run with its evidence as TSV");
  app.add_option("--only", only_case, "Corpus mode: only this case (SCAN/K)");
  app.add_option("--dump", dump_dir, "Corpus mode: write each case's clouds and its combwatch register3d command under this folder");
  app.add_option("--starts", starts, "Random predicted motions per case")->capture_default_str();
  app.add_option("--seed", seed, "Seed of the view pair and the starts")->capture_default_str();
  app.add_option("--theta-error-deg", theta_error, "Prediction error in theta, uniform +-")->capture_default_str();
  app.add_option("--translation-error", translation_error, "Prediction error in tx and tz, uniform +- this * extent")->capture_default_str();
  app.add_option("--overlap", overlap, "Shared share of the surface (or points), |A and B| / |A or B|")->capture_default_str();
  std::string overlap_measure = "surface";
  app.add_option("--overlap-measure", overlap_measure, "What --overlap counts: surface (occupied voxels) or points")
      ->check(CLI::IsMember({"surface", "points"}))->capture_default_str();
  app.add_option("--ga-generations", st.ga_generations, "GA generations")->capture_default_str();
  app.add_option("--abc-cycles", st.abc_cycles, "ABC cycles")->capture_default_str();
  std::string rectify = "none";
  app.add_option("--rectify", rectify, "none | shared (principal-axis levelling)")->check(CLI::IsMember({"shared", "none"}))->capture_default_str();
  app.add_option("--verify", d.verify_candidates, "Candidates the fine ICP verifies (abc, ga)")->capture_default_str();
  app.add_option("--verify-points", d.verify_points, "Scene points of each candidate's ICP")->capture_default_str();
  app.add_option("--inlier-cells", d.inlier_cells, "The search's inlier distance floor, cells")->capture_default_str();
  app.add_option("--inlier-sigmas", d.inlier_sigmas, "The search's inlier distance, roughness multiples")->capture_default_str();
  app.add_option("--theta-grid-share", d.abc.theta_grid_share, "Share of the initial colony / population on a theta grid")->capture_default_str();
  app.add_option("--inlier-start-scale", st.inlier_start, "Graduated inlier distance of the search: first-quarter scale")->capture_default_str();
  app.add_option("--weak-restarts", d.weak_restarts, "Weak-direction restarts per side (0 = off)")->capture_default_str();
  app.add_option("--weak-axes", d.weak_axes, "Eigenvectors the restarts follow, weakest first")->capture_default_str();
  app.add_option("--weak-rounds", d.weak_rounds, "Weak-direction restart rounds")->capture_default_str();
  app.add_option("--weak-step-cells", d.weak_step_cells, "Weak-direction restart step, cells (0 = truncation)")->capture_default_str();
  app.add_option("--verify-sigmas", d.verify_inlier_sigmas, "The verification's inlier distance in residual sigmas")->capture_default_str();
  app.add_option("--restart-candidates", d.restart_candidates, "Verified candidates the restarts run from")->capture_default_str();
  app.add_option("--search-rounds", d.search_rounds, "Search rounds at most (abc, ga)")->capture_default_str();
  app.add_option("--min-search-rounds", d.min_search_rounds, "Search rounds always run")->capture_default_str();
  app.add_option("--max-polish", d.max_polish, "Refits from a stronger alternative (0 = off)")->capture_default_str();
  app.add_option("--ga-restart-candidates", st.ga_restart_candidates,
                 "The GA's own --restart-candidates (0 = the same), to compare the methods at equal success");
  app.add_option("--distinct-cells", d.reliability.distinct_cells, "Verdict: an alternative counts when it ends this many cells RMS away")
      ->capture_default_str();
  app.add_option("--max-ambiguity", d.reliability.max_ambiguity, "Verdict: the ambiguity limit")->capture_default_str();
  app.add_option("--max-slide-support", d.reliability.max_slide_support, "Verdict: the slide-support limit")->capture_default_str();
  std::vector<double> prediction_error;
  app.add_option("--prediction-error", prediction_error,
                 "Verdict: DEG,FRACTION, the prediction's stated error bound, the translation as a share of each scan's "
                 "extent (the corpus cuts predictions up to 12 deg and 0.05; combwatch register3d --prediction-error "
                 "takes it in the clouds' units); default: not stated")
      ->delimiter(',')
      ->expected(2)
      ->check(CLI::NonNegativeNumber);
  bool no_restart_alternatives = false;
  app.add_flag("--no-restart-alternatives", no_restart_alternatives, "Verdict: weigh the verified candidates only, not the restarts' ends");
  bool no_prediction_candidate = false;
  app.add_flag("--no-prediction-candidate", no_prediction_candidate, "Leave the prediction out of the verified candidates");
  bool list_failures = false;
  app.add_flag("--list-failures", list_failures, "Print each failed start (method, start, errors) to stderr");
  std::vector<std::string> only;
  app.add_option("--methods", only, "Run only these (abc, ga, icp, icp-fine, pcl-icp)")->delimiter(',');
  CLI11_PARSE(app, argc, argv);
  d.verify_prediction = !no_prediction_candidate;
  if (!prediction_error.empty()) {
    d.reliability.prediction_error_deg = prediction_error[0];
    st.prediction_error_fraction = prediction_error[1];
  }
  d.restart_alternatives = !no_restart_alternatives;
  ParseEnum(rectify, &d.rectify);  // checked by IsMember above
  if (cases.empty() == scans.empty()) {
    std::fprintf(stderr, "register3d_bench: give --case (starts mode) or --scan (corpus mode), not both\n");
    return 2;
  }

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
  if (!scans.empty()) {
    co.seed = seed;
    return RunCorpus(scans, methods, st, co, threads, tsv, only_case, dump_dir);
  }
  std::map<std::string, std::map<std::string, Row>> table;
  std::vector<std::string> case_names;
  FILE* starts_tsv = tsv.empty() ? nullptr : std::fopen(tsv.c_str(), "w");
  if (!tsv.empty() && !starts_tsv) { std::fprintf(stderr, "register3d_bench: cannot write %s\n", tsv.c_str()); return 1; }
  if (starts_tsv)
    std::fprintf(starts_tsv, "case\tstart\tmethod\trot_err_deg\ttrans_err_pct\tright\treliable\toverlap_share\tresidual_ratio\t"
                             "ambiguity\tcondition\tslide_support\tcpu_ms\treason\n");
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
        const Outcome r = RunMethod(m, *pair, start, OptionsFor(m, st, seed + s));
        Row& row = table[name][m];
        ++row.runs;
        row.ms.push_back(r.ms);
        row.cpu_ms.push_back(r.cpu_ms);
        if (r.search_ms >= 0) row.search_ms.push_back(r.search_ms);
        if (!r.ran) continue;
        double rot, trans;
        const bool ok = bench3d::Succeeded(r.estimate, *pair, &rot, &trans);
        const bool flagged = r.has_verdict && !r.verdict.reliable;
        row.successes += ok;
        row.wrong_unflagged += !ok && !flagged;
        row.right_flagged += ok && flagged;
        if (starts_tsv) {
          const register3d::Reliability& e = r.verdict;
          std::fprintf(starts_tsv, "%s\t%d\t%s\t%.3f\t%.3f\t%d\t%d\t%.4f\t%.3f\t%.3f\t%.4f\t%.3f\t%.1f\t%s\n", name.c_str(), s,
                       m.c_str(), rot, 100 * trans / pair->extent, ok, !flagged, e.overlap_share, e.residual_ratio, e.ambiguity,
                       e.condition, e.slide_support, r.cpu_ms, e.reason.c_str());
        }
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
  if (starts_tsv) std::fclose(starts_tsv);
  std::printf("| case | method | success | rate | right, flagged | wrong, unflagged | median CPU ms | mean CPU ms | median wall ms | median search ms | median rot err (deg) | median trans err (%% extent) |\n");
  std::printf("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |\n");
  for (const auto& c : case_names) {
    for (const auto& m : methods) {
      const Row& r = table[c][m];
      double mean = 0;
      for (double v : r.cpu_ms) mean += v;
      mean /= std::max<size_t>(1, r.cpu_ms.size());
      char search[32] = "-";
      if (!r.search_ms.empty()) std::snprintf(search, sizeof search, "%.1f", Median(r.search_ms));
      std::printf("| %s | %s | %d/%d | %.0f%% | %d | %d | %.1f | %.1f | %.1f | %s | %.2f | %.2f |\n", c.c_str(), m.c_str(), r.successes,
                  r.runs, 100.0 * r.successes / std::max(1, r.runs), r.right_flagged, r.wrong_unflagged, Median(r.cpu_ms), mean, Median(r.ms), search,
                  Median(r.rot_err), Median(r.trans_err_pct));
    }
  }
  return 0;
}
