// The columns of one template row that an affine maps inside a box: each
// image coordinate is linear in u, so the row's visible part is an interval.
// Shared by the KLT's pixel selection and the bee colony's coarse scorer.
#pragma once

#include <algorithm>
#include <cmath>

#include "core/affine.h"

namespace combwatch {

// Columns [u0, u1] of template row v (0 <= u < template_w) that t maps into
// [x_lo, x_hi] x [y_lo, y_hi]. False when none. Decided in double before
// converting: a near-zero slope puts a bound far outside int's range.
inline bool RowInterval(const Affine2& t, int v, int template_w, double x_lo, double x_hi, double y_lo, double y_hi,
                        int* u0, int* u1) {
  double lo = 0, hi = template_w - 1;
  auto clip = [&](double slope, double offset, double min_v, double max_v) {
    // min_v <= slope * u + offset <= max_v
    if (std::abs(slope) < 1e-12) {
      if (offset < min_v || offset > max_v) hi = -1;
      return;
    }
    double a = (min_v - offset) / slope, b = (max_v - offset) / slope;
    if (a > b) std::swap(a, b);
    lo = std::max(lo, a);
    hi = std::min(hi, b);
  };
  clip(t.a, t.b * v + t.tx, x_lo, x_hi);
  clip(t.c, t.d * v + t.ty, y_lo, y_hi);
  if (!(lo <= hi)) return false;
  *u0 = int(std::ceil(std::clamp(lo, -1.0, double(template_w))));
  *u1 = int(std::floor(std::clamp(hi, -1.0, double(template_w))));
  return *u0 <= *u1;
}

}  // namespace combwatch
