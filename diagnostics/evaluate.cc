#include "diagnostics/evaluate.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdio>
#include <map>
#include <sstream>
#include <tuple>

#include <Eigen/Dense>

#include "core/posegraph/pose_graph.h"

namespace combwatch {
namespace {

// RMS and worst frame (RMS over the 3x3 grid) of estimate against truth after
// the one affine G that best takes every estimated grid point onto its true
// position (least squares over all frames and points).
std::pair<double, double> AlignedErrorPx(const std::vector<Affine2>& estimate, const std::vector<Affine2>& truth,
                                         int width, int height) {
  std::vector<std::array<double, 2>> grid;
  for (int gy = 0; gy < 3; ++gy)
    for (int gx = 0; gx < 3; ++gx) grid.push_back({0.5 * gx * (width - 1), 0.5 * gy * (height - 1)});
  Eigen::Matrix3d ata = Eigen::Matrix3d::Zero();
  Eigen::Vector3d atx = Eigen::Vector3d::Zero(), aty = Eigen::Vector3d::Zero();
  // Centred on the first frame's centre for conditioning.
  double ox, oy;
  estimate[0].Apply(0.5 * (width - 1), 0.5 * (height - 1), &ox, &oy);
  for (size_t k = 0; k < estimate.size(); ++k)
    for (const auto& p : grid) {
      double ex, ey, tx, ty;
      estimate[k].Apply(p[0], p[1], &ex, &ey);
      truth[k].Apply(p[0], p[1], &tx, &ty);
      const Eigen::Vector3d a(ex - ox, ey - oy, 1.0);
      ata += a * a.transpose();
      atx += a * tx;
      aty += a * ty;
    }
  const Eigen::Vector3d gx = ata.ldlt().solve(atx), gy = ata.ldlt().solve(aty);
  double ss = 0, worst = 0;
  for (size_t k = 0; k < estimate.size(); ++k) {
    double fs = 0;
    for (const auto& p : grid) {
      double ex, ey, tx, ty;
      estimate[k].Apply(p[0], p[1], &ex, &ey);
      truth[k].Apply(p[0], p[1], &tx, &ty);
      const Eigen::Vector3d a(ex - ox, ey - oy, 1.0);
      const double dx = gx.dot(a) - tx, dy = gy.dot(a) - ty;
      fs += dx * dx + dy * dy;
    }
    ss += fs / double(grid.size());
    worst = std::max(worst, std::sqrt(fs / double(grid.size())));
  }
  return {std::sqrt(ss / double(estimate.size())), worst};
}

}  // namespace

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
  std::vector<Affine2> odometry, map, truth;
  for (const Frame& f : frames) {
    odometry.push_back(f.odometry);
    map.push_back(f.map);
    truth.push_back(f.truth);
  }
  std::tie(ev.odometry_aligned_rms_px, ev.odometry_aligned_max_px) = AlignedErrorPx(odometry, truth, w, h);
  std::tie(ev.map_aligned_rms_px, ev.map_aligned_max_px) = AlignedErrorPx(map, truth, w, h);
  return ev;
}

std::string PoseEvaluation::ToText() const {
  char buf[512];
  std::snprintf(buf, sizeof buf,
                "pose error vs truth relative to frame %d (RMS of the 3x3 grid, px) over %zu frames:\n"
                "  odometry: RMS %.3f, worst %.3f\n  map:      RMS %.3f, worst %.3f\n"
                "after the best global affine fit to the truth (the map's own scale, rotation and shear removed):\n"
                "  odometry: RMS %.3f, worst %.3f\n  map:      RMS %.3f, worst %.3f\n",
                reference_index, frames, odometry_rms_px, odometry_max_px, map_rms_px, map_max_px,
                odometry_aligned_rms_px, odometry_aligned_max_px, map_aligned_rms_px, map_aligned_max_px);
  return buf;
}

}  // namespace combwatch
