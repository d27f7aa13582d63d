#include "bench/static_camera_tiles.h"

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

}  // namespace combwatch::bench

#include "core/scan/scan.h"

namespace combwatch::bench {

Status WriteBeesbookScan(const std::vector<cv::Mat>& frames, const std::filesystem::path& out,
                         const BeesbookScanOptions& o) {
  const cv::Rect bounds = o.comb & cv::Rect(0, 0, frames.at(0).cols, frames.at(0).rows);
  const int dx = std::max(1, int(std::lround(o.step_x * o.width)));
  const int dy = std::max(1, int(std::lround(o.step_y * o.height)));
  const int cols = (bounds.width - o.phase_x - o.width) / dx + 1;
  const int rows = (bounds.height - o.phase_y - o.height) / dy + 1;
  if (cols < 2 || rows < 1) return Error{"beesbook scan: tiles do not fit the comb region"};
  ScanMeta meta;
  meta.scan_id = o.scan_id;
  meta.robot = "beesbook";
  meta.side = "A";
  meta.pixel_size_um = 40.0;
  meta.width = o.width;
  meta.height = o.height;
  meta.mm_to_px = {25.0, 0.0, 0.0, 25.0};
  auto writer = ScanWriter::Create(out, meta);
  if (!writer.ok()) return writer.error();
  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> noise(0.0, o.noise_px);
  std::vector<Affine2> truth;
  const int64_t t0 = 1468952493097618000;  // the 2016 frames' first timestamp
  const int64_t frame_ns = 250000000, row_ns = 2000000000;
  int64_t t = t0;
  int index = 0;
  for (int r = 0; r < rows; ++r) {
    double drift = 0;
    for (int c = 0; c < cols; ++c) {
      const int cc = (r % 2 == 0) ? c : cols - 1 - c;
      const int x = bounds.x + o.phase_x + cc * dx, y = bounds.y + o.phase_y + r * dy;
      const cv::Mat& frame = frames[size_t(index) % frames.size()];
      const cv::Mat tile = frame(cv::Rect(x, y, o.width, o.height)).clone();
      Status st = writer->AddFrame(index, t, tile);
      if (!st.ok()) return st;
      // World pixels are frame pixels of the static camera, so the true pose is a translation.
      truth.push_back(Affine2::Translation(x, y));
      drift += o.drift_px;
      const double ox = x + ((r % 2 == 0) ? drift : -drift) + noise(rng), oy = y + noise(rng);
      // Reports just before and after the frame, both at the odometry position, so
      // interpolation gives exactly it.
      for (int64_t dt : {-1000000, 1000000}) {
        st = writer->AddPosition({t + dt, ox / 25.0, oy / 25.0});
        if (!st.ok()) return st;
      }
      t += frame_ns;
      ++index;
    }
    t += row_ns;
  }
  Status st = writer->WriteTruth(truth);
  if (!st.ok()) return st;
  auto done = writer->Finish();
  if (!done.ok()) return done.error();
  return Status::Ok();
}

}  // namespace combwatch::bench
