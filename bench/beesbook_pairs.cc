#include "bench/beesbook_pairs.h"

#include <algorithm>
#include <cmath>
#include <random>

#include <opencv2/imgcodecs.hpp>

namespace combwatch::bench {

Result<std::vector<cv::Mat>> LoadBeesbookFrames(const std::filesystem::path& dir, const std::string& prefix) {
  std::vector<std::filesystem::path> files;
  std::error_code ec;
  for (const auto& entry : std::filesystem::directory_iterator(dir, ec)) {
    const std::string name = entry.path().filename().string();
    if (name.rfind(prefix, 0) == 0 && entry.path().extension() == ".png") files.push_back(entry.path());
  }
  if (ec) return Error{dir.string() + ": " + ec.message()};
  std::sort(files.begin(), files.end());
  std::vector<cv::Mat> frames;
  for (const auto& f : files) {
    cv::Mat m = cv::imread(f.string(), cv::IMREAD_GRAYSCALE);
    if (m.empty()) return Error{f.string() + ": cannot decode"};
    frames.push_back(m);
  }
  if (frames.size() < 2) return Error{dir.string() + ": fewer than two frames named " + prefix + "*.png"};
  return frames;
}

std::vector<TilePair> MakeTilePairs(const std::vector<cv::Mat>& frames, int count, const TilePairOptions& o) {
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> unit(0.0, 1.0);
  std::vector<TilePair> pairs;
  const cv::Rect bounds = o.comb & cv::Rect(0, 0, frames[0].cols, frames[0].rows);
  while (int(pairs.size()) < count) {
    TilePair p;
    p.frame_i = int(unit(rng) * frames.size()) % int(frames.size());
    p.frame_j = (p.frame_i + 1 + int(unit(rng) * (frames.size() - 1))) % int(frames.size());
    const double step = (o.step_min + unit(rng) * (o.step_max - o.step_min)) * o.width;
    const double dx = (unit(rng) < 0.5 ? -1 : 1) * std::round(step);
    const double dy = std::round((unit(rng) * 2 - 1) * o.max_dy_px);
    const int span_x = bounds.width - o.width - int(std::abs(dx));
    const int span_y = bounds.height - o.height - int(std::abs(dy));
    if (span_x <= 0 || span_y <= 0) break;
    // Window i at (xi, yi), window j at (xi + dx, yi + dy): pixel (u, v) of j
    // is pixel (u + dx, v + dy) of i.
    const int xi = bounds.x + int(unit(rng) * span_x) + (dx < 0 ? int(-dx) : 0);
    const int yi = bounds.y + int(unit(rng) * span_y) + (dy < 0 ? int(-dy) : 0);
    p.tile_i = frames[p.frame_i](cv::Rect(xi, yi, o.width, o.height));
    p.tile_j = frames[p.frame_j](cv::Rect(xi + int(dx), yi + int(dy), o.width, o.height));
    p.truth = Affine2::Translation(dx, dy);
    const double r = o.init_error_px * std::sqrt(unit(rng)), phi = unit(rng) * 2 * M_PI;
    p.init = Affine2::Translation(dx + r * std::cos(phi), dy + r * std::sin(phi));
    pairs.push_back(p);
  }
  return pairs;
}

double TransformError(const Affine2& a, const Affine2& b, int w, int h) {
  const double pts[5][2] = {{0, 0}, {double(w - 1), 0}, {0, double(h - 1)}, {double(w - 1), double(h - 1)},
                            {(w - 1) / 2.0, (h - 1) / 2.0}};
  double m = 0;
  for (const auto& p : pts) {
    double xa, ya, xb, yb;
    a.Apply(p[0], p[1], &xa, &ya);
    b.Apply(p[0], p[1], &xb, &yb);
    m = std::max(m, std::hypot(xa - xb, ya - yb));
  }
  return m;
}

}  // namespace combwatch::bench
