#include "bench/mapping/synthetic_graph.h"

#include <cmath>
#include <random>

namespace combwatch::bench {

SyntheticGraph MakeSyntheticGraph(const SyntheticGraphOptions& o) {
  SyntheticGraph g;
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> normal(0.0, 1.0);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  const size_t n = size_t(o.rows) * size_t(o.cols);
  g.truth.resize(n);
  g.odometry.resize(n);
  const double cu = 0.5 * (o.width - 1), cv = 0.5 * (o.height - 1);
  auto index = [&](int r, int col) {  // serpentine: capture order
    return size_t(r) * size_t(o.cols) + size_t(r % 2 == 0 ? col : o.cols - 1 - col);
  };
  double walk_x = 0, walk_y = 0;
  for (int r = 0; r < o.rows; ++r) {
    if (r > 0) {
      walk_x += o.odometry_row_walk_px * normal(rng);
      walk_y += o.odometry_row_walk_px * normal(rng);
    }
    for (int col = 0; col < o.cols; ++col) {
      const size_t k = index(r, col);
      const double x = col * o.step_x_px, y = r * o.step_y_px;
      const double theta = 0.0015 + 0.0003 * normal(rng), scale = 1 + 0.0003 * normal(rng),
                   shear = 0.0003 * normal(rng);
      Affine2 p;
      p.a = std::cos(theta) * scale;
      p.b = std::cos(theta) * shear - std::sin(theta) * scale;
      p.c = std::sin(theta) * scale;
      p.d = std::sin(theta) * shear + std::cos(theta) * scale;
      p.tx = x + cu - (p.a * cu + p.b * cv);
      p.ty = y + cv - (p.c * cu + p.d * cv);
      g.truth[k] = p;
      g.odometry[k] = Affine2::Translation(x * (1 + o.odometry_scale_error) + walk_x + o.odometry_noise_px * normal(rng),
                                           y + walk_y + o.odometry_noise_px * normal(rng));
    }
  }
  auto add = [&](size_t i, size_t j) {
    if (o.max_edges && g.edges.size() >= o.max_edges) return;
    Affine2 t = g.truth[i].Inverse() * g.truth[j];
    // Noise: a small random affine that moves the corners by ~noise_px.
    const double s = o.noise_px / std::hypot(cu, cv);
    t.a += s * normal(rng);
    t.b += s * normal(rng);
    t.c += s * normal(rng);
    t.d += s * normal(rng);
    t.tx += o.noise_px * normal(rng);
    t.ty += o.noise_px * normal(rng);
    const bool wrong = unit(rng) < o.outlier_share;
    if (wrong) (unit(rng) < 0.5 ? t.tx : t.ty) += (unit(rng) < 0.5 ? -1 : 1) * o.outlier_px;
    g.edges.push_back({int(i), int(j), t, 1.0});
    g.outlier.push_back(wrong);
  };
  for (int r = 0; r < o.rows; ++r)
    for (int col = 0; col + 1 < o.cols; ++col) add(index(r, col), index(r, col + 1));
  for (int r = 0; r + 1 < o.rows; ++r)
    for (int col = 0; col < o.cols; ++col)
      for (int m = 0; m < o.inter_neighbours; ++m) {
        const int c2 = col + (m % 2 == 0 ? m / 2 : -(m + 1) / 2);
        if (c2 >= 0 && c2 < o.cols) add(index(r, col), index(r + 1, c2));
      }
  for (int step = 2; step <= o.intra_steps; ++step)
    for (int r = 0; r < o.rows; ++r)
      for (int col = 0; col + step < o.cols; ++col) add(index(r, col), index(r, col + step));
  return g;
}

double PoseRmsPx(const std::vector<Affine2>& poses, const std::vector<Affine2>& truth, int width, int height) {
  if (poses.empty() || poses.size() != truth.size()) return NAN;
  double ss = 0;
  for (size_t k = 0; k < poses.size(); ++k) {
    const double e = RelativePoseErrorPx(poses[0], poses[k], truth[0], truth[k], width, height);
    ss += e * e;
  }
  return std::sqrt(ss / double(poses.size()));
}

}  // namespace combwatch::bench
