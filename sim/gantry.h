// The gantry: serpentine plan, true motion, true camera poses and the
// positions it reports over CAN with odometry errors (internal to sim/).
//
// True motion (seconds after frame 0, CAN clock): constant speed along each
// row through the frame positions, with a short straight run-in and run-out of
// `run_s` around the row so that the report samples next to a frame lie on the
// same straight line; between rows a parabolic turnaround in x (the direction
// reverses) and a smoothstep in y; at the very start and end the gantry
// accelerates from and brakes to rest.
//
// Reported position = true position with, in order: backlash as a play
// operator on x (the reading lags the carriage by backlash/2 in the direction
// of travel and stays put while the slack is taken up after a reversal), scale
// error per axis, squareness (y picks up squareness * x), a per-row drift that
// random-walks from row to row (blended during the row change), persistent
// jumps at random times between frames, and white noise per report. Frame
// timestamps are on the camera clock, clock_offset_ms ahead of the CAN clock.
#pragma once

#include <array>
#include <cstdint>
#include <vector>

#include "core/affine.h"
#include "core/scan/scan.h"
#include "sim/sim.h"

namespace combwatch::sim::detail {

struct FramePlan {
  int row = 0;
  int col = 0;       // column on the comb, 0 = leftmost
  double time_s = 0;  // CAN clock, after frame 0
  double x_mm = 0, y_mm = 0;  // true gantry position
  Affine2 pose;       // true pose, image px -> world px
};

struct OdometryJump {
  double time_s = 0;
  double dx_mm = 0, dy_mm = 0;
};

class GantryModel {
 public:
  GantryModel(const SimOptions& options);

  size_t frame_count() const { return frames_.size(); }
  const FramePlan& frame(size_t k) const { return frames_[k]; }
  int64_t frame_timestamp_ns(size_t k) const;
  std::array<double, 2> TruePosition(double t) const;
  const std::vector<PositionSample>& reports() const { return reports_; }
  const std::vector<OdometryJump>& jumps() const { return jumps_; }
  double step_x_mm() const { return step_x_mm_; }
  double step_y_mm() const { return step_y_mm_; }
  double speed_mm_per_s() const { return speed_; }

 private:
  // Row r whose run or following turnaround holds t; turn in [0, 1] during the
  // turnaround to row r + 1, else -1.
  void Phase(double t, int* row, double* turn) const;
  std::array<double, 2> Drift(double t) const;
  void PlanFrames(const SimOptions& options);
  void PlanReports(const SimOptions& options);

  GantryOptions gantry_;
  double step_x_mm_ = 0, step_y_mm_ = 0, speed_ = 0;
  double row_period_s_ = 0, row_run_s_ = 0, run_s_ = 0, turn_s_ = 0, brake_s_ = 0.5;
  int64_t clock_offset_ns_ = 0;
  std::vector<FramePlan> frames_;
  std::vector<std::array<double, 2>> row_drift_mm_;
  std::vector<OdometryJump> jumps_;
  std::vector<PositionSample> reports_;
};

}  // namespace combwatch::sim::detail
