// A 2D affine transform, the one pose type of combwatch.
//
// Convention (SCAN_FORMAT.md, "Poses, pairs and corrections"):
//   [X, Y] = [[a, b], [c, d]] [u, v] + [tx, ty]
// for image pixel (u, v): origin at the top-left pixel centre, u to the right,
// v down. A frame pose takes image pixels to world pixels. The relative
// transform of a pair is T_ij = T_i^-1 T_j: it takes pixels of image j to
// pixels of image i.
#pragma once

#include <algorithm>
#include <array>
#include <cmath>

namespace combwatch {

struct Affine2 {
  double a = 1, b = 0, tx = 0;
  double c = 0, d = 1, ty = 0;

  static Affine2 Identity() { return {}; }
  static Affine2 Translation(double x, double y) { return {1, 0, x, 0, 1, y}; }
  // Row-major [a, b, tx, c, d, ty], the order of truth.csv and diagnostics.json.
  static Affine2 FromArray(const std::array<double, 6>& p) { return {p[0], p[1], p[2], p[3], p[4], p[5]}; }
  std::array<double, 6> ToArray() const { return {a, b, tx, c, d, ty}; }

  // this ∘ other: first other, then this.
  Affine2 operator*(const Affine2& o) const {
    return {a * o.a + b * o.c, a * o.b + b * o.d, a * o.tx + b * o.ty + tx,
            c * o.a + d * o.c, c * o.b + d * o.d, c * o.tx + d * o.ty + ty};
  }

  double Determinant() const { return a * d - b * c; }

  // Undefined for a singular transform; callers check Determinant() where
  // the transform comes from data.
  Affine2 Inverse() const {
    const double det = Determinant();
    const double ia = d / det, ib = -b / det, ic = -c / det, id = a / det;
    return {ia, ib, -(ia * tx + ib * ty), ic, id, -(ic * tx + id * ty)};
  }

  void Apply(double u, double v, double* x, double* y) const {
    *x = a * u + b * v + tx;
    *y = c * u + d * v + ty;
  }

  // Frobenius norm of the linear part minus identity: the "affine deviation".
  double AffineDeviation() const {
    return std::sqrt((a - 1) * (a - 1) + b * b + c * c + (d - 1) * (d - 1));
  }
};

// The linear part of an affine split into the parts a mechanic can act on.
// A = R(rotation) * [[sx, shear], [0, sy]] (QR with positive diagonal).
struct AffineParts {
  double rotation_rad = 0;  // counter-clockwise in the (u right, v down) frame is clockwise on screen
  double scale_x = 1, scale_y = 1;
  double shear = 0;  // upper-triangular shear factor, dimensionless
  // Mean scale deviation from 1, the figure a tilted camera or a focus change moves.
  double ScaleDeviation() const { return 0.5 * (scale_x + scale_y) - 1.0; }
};

inline AffineParts Decompose(const Affine2& t) {
  AffineParts p;
  const double sx = std::hypot(t.a, t.c);
  p.rotation_rad = std::atan2(t.c, t.a);
  p.scale_x = sx;
  const double cr = std::cos(p.rotation_rad), sr = std::sin(p.rotation_rad);
  // R^T A = [[sx, m], [0, sy]]
  const double m = cr * t.b + sr * t.d;
  p.scale_y = -sr * t.b + cr * t.d;
  p.shear = sx != 0 ? m / sx : 0;
  return p;
}

// Largest distance between where two transforms put the points of a 3x3 grid
// spanning a w x h image (corners, edge midpoints, centre): how far apart two
// estimates of one pose or pair are, in pixels, anywhere on the frame.
inline double MaxGridDisplacement(const Affine2& p, const Affine2& q, int w, int h) {
  double m = 0;
  for (int gy = 0; gy < 3; ++gy) {
    for (int gx = 0; gx < 3; ++gx) {
      const double u = 0.5 * gx * (w - 1), v = 0.5 * gy * (h - 1);
      double xp, yp, xq, yq;
      p.Apply(u, v, &xp, &yp);
      q.Apply(u, v, &xq, &yq);
      m = std::max(m, std::hypot(xp - xq, yp - yq));
    }
  }
  return m;
}

}  // namespace combwatch
