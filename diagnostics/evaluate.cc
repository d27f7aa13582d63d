#include "diagnostics/evaluate.h"

#include <algorithm>
#include <cstdio>
#include <map>
#include <sstream>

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

}  // namespace combwatch
