#include "sim/gantry.h"

#include <algorithm>
#include <cmath>

#include "sim/random.h"

namespace combwatch::sim::detail {

GantryModel::GantryModel(const SimOptions& options) : gantry_(options.gantry) {
  const GantryOptions& g = options.gantry;
  const double px_mm = g.pixel_size_um / 1000.0;
  step_x_mm_ = g.width * (1.0 - g.overlap_x) * px_mm;
  step_y_mm_ = g.height * (1.0 - g.overlap_y) * px_mm;
  speed_ = g.cols > 1 ? step_x_mm_ / g.frame_interval_s : 0.0;
  row_run_s_ = (g.cols - 1) * g.frame_interval_s;
  row_period_s_ = row_run_s_ + g.row_change_s;
  run_s_ = std::min(0.25, 0.25 * g.row_change_s);
  turn_s_ = g.row_change_s - 2 * run_s_;
  clock_offset_ns_ = std::llround(options.odometry.clock_offset_ms * 1e6);
  PlanFrames(options);
  PlanReports(options);
}

void GantryModel::PlanFrames(const SimOptions& options) {
  const GantryOptions& g = options.gantry;
  const AffineTruthOptions& a = options.affine;
  const double mm_to_px = 1000.0 / g.pixel_size_um;
  const double cu = 0.5 * (g.width - 1), cv = 0.5 * (g.height - 1);
  frames_.resize(static_cast<size_t>(g.rows) * g.cols);
  for (int r = 0; r < g.rows; ++r) {
    for (int j = 0; j < g.cols; ++j) {
      const size_t k = static_cast<size_t>(r) * g.cols + j;
      FramePlan& f = frames_[k];
      f.row = r;
      f.col = r % 2 == 0 ? j : g.cols - 1 - j;
      f.time_s = r * row_period_s_ + j * g.frame_interval_s;
      f.x_mm = f.col * step_x_mm_;
      f.y_mm = r * step_y_mm_;
      // Camera affine about the image centre: a tilted mount plus a little
      // per-frame wobble of rotation, scale and shear.
      const uint64_t h = Hash(options.seed, kStreamAffine, k);
      const double theta = a.rotation_rad + a.rotation_sigma_rad * ToGaussian(Hash(h, 0));
      const double scale = 1.0 + a.scale_sigma * ToGaussian(Hash(h, 1));
      const double shear = a.shear_sigma * ToGaussian(Hash(h, 2));
      const double ct = std::cos(theta), st = std::sin(theta);
      Affine2& p = f.pose;
      p.a = ct * scale;
      p.b = ct * shear - st * scale;
      p.c = st * scale;
      p.d = st * shear + ct * scale;
      p.tx = mm_to_px * f.x_mm + cu - (p.a * cu + p.b * cv);
      p.ty = mm_to_px * f.y_mm + cv - (p.c * cu + p.d * cv);
    }
  }
}

int64_t GantryModel::frame_timestamp_ns(size_t k) const {
  return gantry_.start_time_ns + std::llround(frames_[k].time_s * 1e9) + clock_offset_ns_;
}

void GantryModel::Phase(double t, int* row, double* turn) const {
  int r = static_cast<int>(std::floor((t + run_s_) / row_period_s_));
  r = std::clamp(r, 0, gantry_.rows - 1);
  *row = r;
  *turn = -1;
  const double tau = t - r * row_period_s_ - row_run_s_ - run_s_;
  if (tau > 0 && r < gantry_.rows - 1) *turn = std::min(1.0, tau / turn_s_);
}

std::array<double, 2> GantryModel::TruePosition(double t) const {
  const int cols = gantry_.cols;
  auto row_start_x = [&](int r) { return r % 2 == 0 ? 0.0 : (cols - 1) * step_x_mm_; };
  auto row_dir = [](int r) { return r % 2 == 0 ? 1.0 : -1.0; };
  const double v = speed_;
  if (t < -run_s_) {
    // Accelerating from rest towards the run-in of row 0.
    const double xs = -v * run_s_;
    const double tau = std::min(-run_s_ - t, brake_s_);
    return {xs - v * tau + v * tau * tau / (2 * brake_s_), 0.0};
  }
  int r;
  double turn;
  Phase(t, &r, &turn);
  const double dir = row_dir(r);
  const double tau = t - r * row_period_s_;
  const double y = r * step_y_mm_;
  if (tau <= row_run_s_ + run_s_) return {row_start_x(r) + dir * v * tau, y};
  const double x_out = row_start_x(r) + dir * v * (row_run_s_ + run_s_);
  if (turn >= 0) {
    const double s = turn;
    const double smooth = s * s * (3 - 2 * s);
    return {x_out + dir * v * turn_s_ * s * (1 - s), y + step_y_mm_ * smooth};
  }
  // Braking to rest after the last row.
  const double tb = std::min(tau - row_run_s_ - run_s_, brake_s_);
  return {x_out + dir * v * (tb - tb * tb / (2 * brake_s_)), y};
}

std::array<double, 2> GantryModel::Drift(double t) const {
  int r;
  double turn;
  Phase(t, &r, &turn);
  if (t < 0) r = 0;
  const auto& d0 = row_drift_mm_[r];
  if (turn < 0) return d0;
  const auto& d1 = row_drift_mm_[r + 1];
  const double s = turn * turn * (3 - 2 * turn);
  return {d0[0] + (d1[0] - d0[0]) * s, d0[1] + (d1[1] - d0[1]) * s};
}

void GantryModel::PlanReports(const SimOptions& options) {
  const OdometryErrorOptions& e = options.odometry;
  const GantryOptions& g = options.gantry;
  const uint64_t seed = options.seed;
  row_drift_mm_.assign(g.rows, {0.0, 0.0});
  for (int r = 1; r < g.rows; ++r) {
    const uint64_t h = Hash(seed, kStreamRowDrift, static_cast<uint64_t>(r));
    row_drift_mm_[r] = {row_drift_mm_[r - 1][0] + e.row_drift_mm * ToGaussian(Hash(h, 0)),
                        row_drift_mm_[r - 1][1] + e.row_drift_mm * ToGaussian(Hash(h, 1))};
  }
  jumps_.clear();
  for (size_t k = 1; k < frames_.size(); ++k) {
    const uint64_t h = Hash(seed, kStreamJump, k);
    if (ToUnit(Hash(h, 0)) >= e.jump_probability) continue;
    OdometryJump j;
    j.time_s = frames_[k - 1].time_s + ToUnit(Hash(h, 1)) * (frames_[k].time_s - frames_[k - 1].time_s);
    const double sign = (Hash(h, 3) & 1) ? 1.0 : -1.0;
    ((Hash(h, 2) & 1) ? j.dx_mm : j.dy_mm) = sign * e.jump_mm;
    jumps_.push_back(j);
  }

  // Reports from before the gantry starts until after it stopped.
  const double margin_s = run_s_ + brake_s_ + 0.2;
  const double t_begin = -margin_s, t_end = frames_.back().time_s + margin_s;
  const int64_t period_ns = std::max<int64_t>(1, std::llround(1e9 / g.report_rate_hz));
  const int64_t first_ns = g.start_time_ns + std::llround(t_begin * 1e9);
  const int64_t count = static_cast<int64_t>(std::ceil((t_end - t_begin) * 1e9 / period_ns)) + 1;
  reports_.resize(static_cast<size_t>(count));
  const double half_backlash = 0.5 * e.backlash_mm;
  // The scan starts moving in +x, so the slack is on that side already.
  double play = TruePosition(t_begin)[0] - half_backlash;
  double jump_x = 0, jump_y = 0;
  size_t next_jump = 0;
  for (int64_t i = 0; i < count; ++i) {
    PositionSample& s = reports_[static_cast<size_t>(i)];
    s.timestamp_ns = first_ns + i * period_ns;
    const double t = static_cast<double>(s.timestamp_ns - g.start_time_ns) * 1e-9;
    const auto p = TruePosition(t);
    play = std::clamp(play, p[0] - half_backlash, p[0] + half_backlash);
    while (next_jump < jumps_.size() && jumps_[next_jump].time_s <= t) {
      jump_x += jumps_[next_jump].dx_mm;
      jump_y += jumps_[next_jump].dy_mm;
      ++next_jump;
    }
    const auto drift = Drift(t);
    const uint64_t h = Hash(seed, kStreamReportNoise, static_cast<uint64_t>(i));
    const double nx = e.noise_mm > 0 ? e.noise_mm * ToGaussian(Hash(h, 0)) : 0.0;
    const double ny = e.noise_mm > 0 ? e.noise_mm * ToGaussian(Hash(h, 1)) : 0.0;
    s.x_mm = (1.0 + e.scale_error_x) * play + drift[0] + jump_x + nx;
    s.y_mm = (1.0 + e.scale_error_y) * p[1] + e.squareness_rad * p[0] + drift[1] + jump_y + ny;
  }
}

}  // namespace combwatch::sim::detail
