// combwatch register3d: scant-overlap registration of two point clouds.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <sstream>

#include <nlohmann/json.hpp>

#include "core/pointcloud/pointcloud.h"
#include "core/register3d/register3d.h"
#include "daemon/cli/cli_common.h"

namespace combwatch::cli {
namespace {

struct Register3dArgs {
  std::string model, scene, out, method = "abc", motion = "0,0,0", rectify = "none", up = "y";
  int population = 50, cycles = 25, generations = 100, verify = 8, search_rounds = 3;
  double theta_range_deg = 25, translation_range = 0.15, cell_fraction = 1.0 / 64;
  std::vector<double> prediction_error;  // DEG, DISTANCE; empty: not stated
  uint64_t seed = 1;
  bool quiet = false;
};

void Bind(CLI::App& c, Register3dArgs& a) {
  c.add_option("MODEL", a.model, "Model cloud (.ply or .pcd)")->required();
  c.add_option("SCENE", a.scene, "Scene cloud (.ply or .pcd), registered into MODEL's frame")->required();
  c.add_option("--motion", a.motion, "Predicted motion THETA_DEG,T1,T2 taking SCENE into MODEL's frame (rotation about --up, translations along the other two axes)")->capture_default_str();
  c.add_option("--out", a.out, "Output directory (created if missing)")->required();
  c.add_option("--method", a.method, "abc | ga | icp")->capture_default_str();
  c.add_option("--up", a.up, "x | y | z: the axis the robot turns about; --motion's translations are along the other two, in order")
      ->capture_default_str();
  c.add_option("--rectify", a.rectify, "none | shared (level both clouds by the model's principal axis nearest y, when within 10 deg: a sensor tilted on a robot turning about the true vertical)")->capture_default_str();
  c.add_option("--population", a.population, "Colony / GA population")->capture_default_str();
  c.add_option("--cycles", a.cycles, "ABC cycles")->capture_default_str();
  c.add_option("--generations", a.generations, "GA generations")->capture_default_str();
  c.add_option("--theta-range-deg", a.theta_range_deg, "Search range around the predicted theta")->capture_default_str();
  c.add_option("--translation-range", a.translation_range, "Search range around the predicted translation, share of the model's extent")->capture_default_str();
  c.add_option("--prediction-error", a.prediction_error,
               "DEG,DISTANCE: the most --motion can be off (rotation in degrees, translation in the clouds' units); "
               "a result farther from it than that and a right result's own error (2 deg, 2% of the extent) is not reliable. "
               "Default: not stated, not weighed")
      ->delimiter(',')
      ->expected(2)
      ->check(CLI::NonNegativeNumber);
  c.add_option("--cell", a.cell_fraction, "GCP cell size, share of the model's extent")->capture_default_str();
  c.add_option("--verify", a.verify, "Fine ICP from this many best distinct search results; the best full-resolution consensus wins")->capture_default_str();
  c.add_option("--search-rounds", a.search_rounds,
               "Search rounds (abc, ga), each from its own seed: two always run, more up to this while the result is not reliable")
      ->capture_default_str();
  c.add_option("--seed", a.seed, "Random seed (same seed, same result)")->capture_default_str();
  c.add_flag("-q,--quiet", a.quiet, "No summary");
}

Result<register3d::PlanarMotion> ParseMotion(const std::string& text) {
  std::stringstream in(text);
  std::string part;
  double v[3];
  int n = 0;
  while (std::getline(in, part, ',')) {
    char* end = nullptr;
    if (n == 3 || part.empty()) return Error{"--motion: want THETA_DEG,TX,TZ, got '" + text + "'"};
    v[n] = std::strtod(part.c_str(), &end);
    if (*end != '\0' || !std::isfinite(v[n])) return Error{"--motion: '" + part + "' is not a number"};
    ++n;
  }
  if (n != 3) return Error{"--motion: want THETA_DEG,TX,TZ, got '" + text + "'"};
  return register3d::PlanarMotion{v[0] * M_PI / 180, v[1], v[2]};
}

int Run(const Register3dArgs& a) {
  auto motion = ParseMotion(a.motion);
  if (!motion.ok()) return Fail(motion.error().message);
  register3d::Register3dOptions o;
  auto wrong = [](const std::string& option, const std::string& names, const std::string& got) {
    return Fail(option + ": want " + names + ", got '" + got + "'");
  };
  if (!ParseEnum(a.method, &o.method)) return wrong("--method", EnumNameList<register3d::Method>(), a.method);
  if (!ParseEnum(a.up, &o.up)) return wrong("--up", EnumNameList<register3d::UpAxis>(), a.up);
  if (!ParseEnum(a.rectify, &o.rectify)) return wrong("--rectify", EnumNameList<register3d::RectifyMode>(), a.rectify);
  o.abc.population = o.ga.population = a.population;
  o.abc.cycles = a.cycles;
  o.ga.generations = a.generations;
  o.abc.seed = o.ga.seed = o.seed = a.seed;
  o.theta_range_deg = a.theta_range_deg;
  o.translation_range_fraction = a.translation_range;
  o.cell_fraction = a.cell_fraction;
  if (!a.prediction_error.empty()) {
    o.reliability.prediction_error_deg = a.prediction_error[0];
    o.reliability.prediction_error_distance = a.prediction_error[1];
  }
  o.verify_candidates = a.verify;
  o.search_rounds = a.search_rounds;
  o.min_search_rounds = std::min(o.min_search_rounds, a.search_rounds);
  std::string why;
  if (!o.IsValid(&why)) return Fail(why);

  auto model = pointcloud::ReadPointCloud(a.model);
  if (!model.ok()) return Fail(model.error().message);
  auto scene = pointcloud::ReadPointCloud(a.scene);
  if (!scene.ok()) return Fail(scene.error().message);
  auto rep = register3d::Register3d(*model, *scene, *motion, o);
  if (!rep.ok()) return Fail(rep.error().message);

  std::error_code ec;
  std::filesystem::create_directories(a.out, ec);
  if (ec) return Fail(a.out + ": cannot create: " + ec.message());
  const std::filesystem::path dir(a.out);
  std::string transform;
  char buf[128];
  for (int r = 0; r < 4; ++r) {
    std::snprintf(buf, sizeof buf, "%.9g %.9g %.9g %.9g\n", rep->transform(r, 0), rep->transform(r, 1), rep->transform(r, 2),
                  rep->transform(r, 3));
    transform += buf;
  }
  if (Status s = WriteText(dir / "transform.txt", transform); !s.ok()) return Fail(s.error().message);
  nlohmann::json j;
  j["method"] = a.method;
  j["rms"] = rep->rms;
  j["overlap"] = rep->overlap;
  j["global"] = {{"cost", rep->global_cost}, {"overlap", rep->global_overlap}, {"iterations", rep->global_iterations},
                 {"evaluations", rep->evaluations}};
  j["icp"] = {{"iterations", rep->icp_iterations}, {"converged", rep->icp_converged}, {"overlap_share", rep->icp_overlap}};
  j["verification"] = {{"candidates", rep->verified},         {"winner_rank", rep->verified_rank},
                       {"consensus", rep->verified_score},      {"restarts", rep->weak_tried},
                       {"restart_rounds_won", rep->weak_won},   {"restart_consensus", rep->restart_score},
                       {"search_rounds", rep->search_rounds},   {"winning_round", rep->winning_round},
                       {"polished", rep->polished}};
  nlohmann::json candidates = nlohmann::json::array();
  for (const auto& c : rep->candidates) {
    const Eigen::Vector3d t = c.transform.topRightCorner<3, 1>();
    candidates.push_back({{"round", c.round},
                          {"search_cost", c.search_cost},
                          {"supported", c.supported},
                          {"contradicted", c.contradicted},
                          {"consensus", c.score},
                          {"translation", {t.x(), t.y(), t.z()}}});
  }
  j["verification"]["verified"] = std::move(candidates);
  j["points"] = {{"model", rep->model_points}, {"scene", rep->scene_points}, {"sifted_model", rep->sifted_model},
                 {"sifted_scene", rep->sifted_scene}, {"quantised_model", rep->quantised_model},
                 {"quantised_scene", rep->quantised_scene}};
  const register3d::Reliability& v = rep->reliability;
  j["reliable"] = v.reliable;
  j["reliability"] = {{"reason", v.reason},
                      {"overlap_share", v.overlap_share},
                      {"residual_ratio", v.residual_ratio},
                      {"ambiguity", v.ambiguity},
                      {"condition", v.condition},
                      {"slide_support", v.slide_support},
                      {"weakest_direction", {v.weakest_direction[0], v.weakest_direction[1], v.weakest_direction[2]}},
                      {"supported", v.supported},
                      {"contradicted", v.contradicted},
                      {"pairs", v.pairs},
                      {"from_prediction_deg", v.from_prediction_deg},
                      {"from_prediction_distance", v.from_prediction_distance},
                      {"limits",
                       {{"min_overlap_share", o.reliability.min_overlap_share},
                        {"max_residual_ratio", o.reliability.max_residual_ratio},
                        {"max_ambiguity", o.reliability.max_ambiguity},
                        {"max_slide_support", o.reliability.max_slide_support},
                        {"slide_cells", o.reliability.slide_cells},
                        {"min_condition", o.reliability.min_condition},
                        {"prediction_error_deg", o.reliability.prediction_error_deg},
                        {"prediction_error_distance", o.reliability.prediction_error_distance},
                        {"prediction_slack_deg", o.reliability.prediction_slack_deg},
                        {"prediction_slack_fraction", o.reliability.prediction_slack_fraction}}}};
  j["extent"] = rep->extent;
  j["cell_size"] = rep->cell_size;
  j["roughness"] = rep->roughness;
  j["inlier_distance"] = rep->inlier_distance;
  j["seconds"] = {{"sift", rep->seconds.sift}, {"quantise", rep->seconds.quantise}, {"global", rep->seconds.global},
                  {"icp", rep->seconds.icp}, {"total", rep->seconds.total}};
  j["transform"] = std::vector<std::vector<double>>(4, std::vector<double>(4));
  for (int r = 0; r < 4; ++r)
    for (int c = 0; c < 4; ++c) j["transform"][r][c] = rep->transform(r, c);
  if (Status s = WriteText(dir / "report.json", j.dump(2) + "\n"); !s.ok()) return Fail(s.error().message);
  if (Status s = pointcloud::WritePly(dir / "merged.ply", register3d::Merge(*model, *scene, rep->transform),
                                      pointcloud::PlyFormat::kBinaryLittleEndian);
      !s.ok())
    return Fail(s.error().message);
  if (!a.quiet) {
    std::printf("register3d (%s): rms %.4g over %zu pairs, %.1f%% of the scene overlapping, %d global iterations, %d icp "
                "iterations, %.2f s; %s; wrote %s\n",
                a.method.c_str(), rep->rms, rep->overlap, 100 * v.overlap_share, rep->global_iterations, rep->icp_iterations,
                rep->seconds.total, v.reliable ? "reliable" : "NOT reliable", a.out.c_str());
  }
  if (!v.reliable) {
    std::fprintf(stderr, "combwatch: register3d: the result is not reliable: %s\n", v.reason.c_str());
    return kExitUnreliable;
  }
  return 0;
}

}  // namespace

void AddRegister3dCommand(CLI::App& app, Subcommands& out) {
  Register<Register3dArgs>(app, out, "register3d",
                           "Register two point clouds with small overlap (bee colony + ICP); writes transform.txt, "
                           "report.json, merged.ply",
                           Bind, Run);
}

}  // namespace combwatch::cli
