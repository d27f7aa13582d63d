#include "diagnostics/evaluate.h"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>

#include "core/posegraph/pose_graph.h"

namespace combwatch {

Result<Evaluation> Evaluate(const Scan& scan, const Diagnosis& diagnosis, double wrong_px, double visible_occlusion) {
  if (!scan.has_truth) return Error{scan.dir.string() + ": no truth.csv to evaluate against"};
  Evaluation ev;
  ev.wrong_px = wrong_px;
  std::map<int, size_t> truth_row;
  const int w = scan.meta.width, h = scan.meta.height;
  std::vector<double> errors, odometry;
  for (const PairDiagnosis& p : diagnosis.pairs) {
    if (p.i < 0 || p.j < 0 || size_t(p.i) >= scan.truth.size() || size_t(p.j) >= scan.truth.size()) {
      return Error{"pair (" + std::to_string(p.i) + ", " + std::to_string(p.j) + ") names a frame without truth"};
    }
    const Affine2 truth = scan.truth[size_t(p.i)].Inverse() * scan.truth[size_t(p.j)];
    PairError e;
    e.i = p.i;
    e.j = p.j;
    e.step = p.step;
    e.success = p.success;
    e.occlusion = p.occlusion;
    e.error_px = MaxGridDisplacement(p.klt.T, truth, w, h);
    e.odometry_error_px = MaxGridDisplacement(p.T_odometry, truth, w, h);
    ev.pairs.push_back(e);
    if (p.step != 1) continue;
    ++ev.adjacent;
    ev.right += e.error_px <= wrong_px;
    odometry.push_back(e.odometry_error_px);
    const bool visible = p.occlusion <= visible_occlusion;
    ev.visible += visible;
    if (!p.success) continue;
    ++ev.accepted;
    ev.visible_accepted += visible;
    errors.push_back(e.error_px);
    ev.max_accepted_error = std::max(ev.max_accepted_error, e.error_px);
    if (e.error_px > wrong_px) ++ev.accepted_wrong;
    else ++ev.accepted_right;
  }
  ev.accepted_error = Stats::Of(errors);
  ev.odometry_error = Stats::Of(odometry);
  return ev;
}

std::string Evaluation::ToText() const {
  char buf[512];
  std::ostringstream o;
  std::snprintf(buf, sizeof buf, "adjacent pairs %zu, accepted %zu (%.1f%%); with occlusion <= 60%%: %zu of %zu (%.1f%%)\n",
                adjacent, accepted, adjacent ? 100.0 * accepted / adjacent : 0.0, visible_accepted, visible,
                visible ? 100.0 * visible_accepted / visible : 0.0);
  o << buf;
  std::snprintf(buf, sizeof buf,
                "T error of accepted pairs (max over a 3x3 grid, px): median %.4f mean %.4f p95 %.4f max %.4f\n",
                accepted_error.median, accepted_error.mean, accepted_error.p95, max_accepted_error);
  o << buf;
  std::snprintf(buf, sizeof buf, "accepted pairs more than %.2f px wrong: %zu\n", wrong_px, accepted_wrong);
  o << buf;
  std::snprintf(buf, sizeof buf, "pairs measured within %.2f px, accepted or not: %zu of %zu (%.1f%%)\n", wrong_px,
                right, adjacent, adjacent ? 100.0 * right / adjacent : 0.0);
  o << buf;
  std::snprintf(buf, sizeof buf, "odometry start error: median %.3f px p95 %.3f px\n", odometry_error.median,
                odometry_error.p95);
  o << buf;
  return o.str();
}

Result<PoseEvaluation> EvaluatePoses(const Scan& scan, const std::map<int, Affine2>& map_poses) {
  if (!scan.has_truth) return Error{scan.dir.string() + ": no truth.csv to evaluate against"};
  PoseEvaluation ev;
  struct Frame { Affine2 odometry, map, truth; };
  std::vector<Frame> frames;
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const int index = scan.frames[k].index;
    const auto it = map_poses.find(index);
    const auto t = scan.OdometryPx(k);
    if (it == map_poses.end() || !t || index < 0 || size_t(index) >= scan.truth.size()) continue;
    if (frames.empty()) ev.reference_index = index;
    frames.push_back({Affine2::Translation((*t)[0], (*t)[1]), it->second, scan.truth[size_t(index)]});
  }
  if (frames.empty()) return Error{"poses.csv names no positioned frame of " + scan.dir.string() + " with truth"};
  double ss_odo = 0, ss_map = 0;
  const int w = scan.meta.width, h = scan.meta.height;
  for (const Frame& f : frames) {
    const double eo = RelativePoseErrorPx(frames[0].odometry, f.odometry, frames[0].truth, f.truth, w, h);
    const double em = RelativePoseErrorPx(frames[0].map, f.map, frames[0].truth, f.truth, w, h);
    ss_odo += eo * eo;
    ss_map += em * em;
    ev.odometry_max_px = std::max(ev.odometry_max_px, eo);
    ev.map_max_px = std::max(ev.map_max_px, em);
  }
  ev.frames = frames.size();
  ev.odometry_rms_px = std::sqrt(ss_odo / double(frames.size()));
  ev.map_rms_px = std::sqrt(ss_map / double(frames.size()));
  return ev;
}

std::string PoseEvaluation::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "pose error vs truth relative to frame %d (RMS of the 3x3 grid, px) over %zu frames:\n"
                "  odometry: RMS %.3f, worst %.3f\n  map:      RMS %.3f, worst %.3f\n",
                reference_index, frames, odometry_rms_px, odometry_max_px, map_rms_px, map_max_px);
  return buf;
}

}  // namespace combwatch
