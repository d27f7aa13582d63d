#include "core/scan/rows.h"

#include <array>
#include <cmath>
#include <optional>

namespace combwatch {

RowAssignment AssignRows(const Scan& scan, double row_change_fraction) {
  RowAssignment out;
  out.row_of.assign(scan.frames.size(), -1);
  const double row_step_px = row_change_fraction * scan.meta.height;
  std::optional<std::array<double, 2>> last;
  int row_dir = 0;  // direction of travel seen so far in the current row
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const auto t = scan.OdometryPx(k);
    if (!t) continue;
    bool new_row = !last.has_value();
    if (last) {
      const double dx = (*t)[0] - (*last)[0], dy = (*t)[1] - (*last)[1];
      const int dir = std::abs(dx) > 1e-6 ? (dx > 0 ? 1 : -1) : 0;
      if (std::abs(dy) > row_step_px || (row_dir != 0 && dir != 0 && dir != row_dir)) {
        new_row = true;
        row_dir = 0;
      } else if (row_dir == 0) {
        row_dir = dir;
      }
    }
    if (new_row) {
      out.rows.emplace_back();
      out.row_direction.push_back(1);
    }
    out.rows.back().push_back(k);
    out.row_of[k] = int(out.rows.size()) - 1;
    if (row_dir != 0) out.row_direction.back() = row_dir;
    last = t;
  }
  return out;
}

}  // namespace combwatch
