// Rows of a serpentine scan from odometry alone.
//
// Frames are taken in capture order; a new row starts when the odometry y
// step exceeds row_change_fraction of the image height or the x direction of
// travel reverses. Unpositioned frames belong to no row (-1). Shared by the
// diagnostics (intra-row pairs) and the mapping job (intra- and inter-row
// pairs), so both agree on what a row is.
#pragma once

#include <array>
#include <cstddef>
#include <optional>
#include <vector>

#include "core/scan/scan.h"

namespace combwatch {

struct RowAssignment {
  std::vector<int> row_of;         // parallel to scan.frames, -1 when unpositioned
  std::vector<int> row_direction;  // per row, +1 (x increasing) / -1
  std::vector<std::vector<size_t>> rows;  // positions in scan.frames, capture order
};

RowAssignment AssignRows(const Scan& scan, double row_change_fraction);

// The causal row rule AssignRows applies and the daemon's streaming
// diagnosis follows frame by frame: a new row starts when odometry y jumps by
// more than row_change_fraction of the image height or x reverses direction.
class RowTracker {
 public:
  RowTracker(double row_change_fraction, int image_height);
  // Row of a positioned frame (odometry in world px); rows count from 0.
  int Add(const std::array<double, 2>& odometry_px);
  // Direction (+1 / -1) of `row` as seen so far (+1 until known).
  int direction(int row) const;
  int rows() const { return int(directions_.size()); }

 private:
  double row_step_px_;
  std::optional<std::array<double, 2>> last_;
  int row_dir_ = 0;
  std::vector<int> directions_;
};

}  // namespace combwatch
