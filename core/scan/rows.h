// Rows of a serpentine scan from odometry alone.
//
// Frames are taken in capture order; a new row starts when the odometry y
// step exceeds row_change_fraction of the image height or the x direction of
// travel reverses. Unpositioned frames belong to no row (-1). Shared by the
// diagnostics (intra-row pairs) and the mapping job (intra- and inter-row
// pairs), so both agree on what a row is.
#pragma once

#include <cstddef>
#include <vector>

#include "core/scan/scan.h"

namespace combwatch {

struct RowAssignment {
  std::vector<int> row_of;         // parallel to scan.frames, -1 when unpositioned
  std::vector<int> row_direction;  // per row, +1 (x increasing) / -1
  std::vector<std::vector<size_t>> rows;  // positions in scan.frames, capture order
};

RowAssignment AssignRows(const Scan& scan, double row_change_fraction);

}  // namespace combwatch
