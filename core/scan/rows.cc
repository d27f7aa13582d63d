#include "core/scan/rows.h"

#include <array>
#include <cmath>
#include <optional>

namespace combwatch {

RowTracker::RowTracker(double row_change_fraction, int image_height)
    : row_step_px_(row_change_fraction * image_height) {}

int RowTracker::Add(const std::array<double, 2>& t) {
  bool new_row = !last_.has_value();
  if (last_) {
    const double dx = t[0] - (*last_)[0], dy = t[1] - (*last_)[1];
    const int dir = std::abs(dx) > 1e-6 ? (dx > 0 ? 1 : -1) : 0;
    if (std::abs(dy) > row_step_px_ || (row_dir_ != 0 && dir != 0 && dir != row_dir_)) {
      new_row = true;
      row_dir_ = 0;
    } else if (row_dir_ == 0) {
      row_dir_ = dir;
    }
  }
  if (new_row) directions_.push_back(1);
  if (row_dir_ != 0) directions_.back() = row_dir_;
  last_ = t;
  return int(directions_.size()) - 1;
}

int RowTracker::direction(int row) const {
  return row >= 0 && row < int(directions_.size()) ? directions_[size_t(row)] : 1;
}

RowAssignment AssignRows(const Scan& scan, double row_change_fraction) {
  RowAssignment out;
  out.row_of.assign(scan.frames.size(), -1);
  RowTracker tracker(row_change_fraction, scan.meta.height);
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const auto t = scan.OdometryPx(k);
    if (!t) continue;
    const int row = tracker.Add(*t);
    if (row >= int(out.rows.size())) out.rows.emplace_back();
    out.rows.back().push_back(k);
    out.row_of[k] = row;
  }
  for (int r = 0; r < tracker.rows(); ++r) out.row_direction.push_back(tracker.direction(r));
  return out;
}

}  // namespace combwatch
