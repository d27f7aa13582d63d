#include "bench/pair_bench.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <random>
#include <sstream>

#include <opencv2/imgproc.hpp>
#include <opencv2/video/tracking.hpp>

#include "core/image/preprocess.h"
#include "core/registration/klt.h"
#include "sim/sim.h"

namespace combwatch::bench {
namespace {

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

double Ms(std::chrono::steady_clock::time_point a, std::chrono::steady_clock::time_point b) {
  return std::chrono::duration<double, std::milli>(b - a).count();
}

}  // namespace

Affine2 EccFromStart(const cv::Mat& tile_i, const cv::Mat& tile_j, const Affine2& init) {
  cv::Mat warp = (cv::Mat_<float>(2, 3) << init.a, init.b, init.tx, init.c, init.d, init.ty);
  cv::Mat mask(tile_j.size(), CV_8U, cv::Scalar(0));
  for (int v = 0; v < mask.rows; ++v)
    for (int u = 0; u < mask.cols; ++u) {
      double x, y;
      init.Apply(u, v, &x, &y);
      if (x >= 0 && y >= 0 && x <= tile_i.cols - 1 && y <= tile_i.rows - 1) mask.at<uint8_t>(v, u) = 255;
    }
  try {
    cv::findTransformECC(tile_j, tile_i, warp, cv::MOTION_AFFINE,
                         cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4), mask, 5);
  } catch (const cv::Exception&) {
    // ECC throws when it diverges; the last iterate stands, as for ours.
  }
  return {warp.at<float>(0, 0), warp.at<float>(0, 1), warp.at<float>(0, 2),
          warp.at<float>(1, 0), warp.at<float>(1, 1), warp.at<float>(1, 2)};
}

Result<std::vector<PairBenchRow>> RunPairBench(const PairBenchOptions& o) {
  std::vector<PairBenchRow> rows;
  for (const cv::Size& size : o.sizes) {
    auto preset = sim::SimOptions::Preset("hive");
    if (!preset.ok()) return preset.error();
    sim::SimOptions so = *preset;
    so.seed = o.seed;
    so.gantry.width = size.width;
    so.gantry.height = size.height;
    so.gantry.rows = 2;
    so.gantry.cols = std::max(4, o.pairs + 1);
    so.bees.coverage = o.bee_coverage;
    so.comb.margin_mm = 20;  // the short bench layout keeps comb past its edges
    so.gantry.overlap_x = 0.75;  // a typical intra-row step (the hive preset steps 2.5 %)
    std::string why;
    if (!so.IsValid(&why)) return Error{"bench sim options: " + why};
    sim::SimScan scan(so);
    std::mt19937_64 rng(o.seed);
    std::uniform_real_distribution<double> unit(0, 1);
    const double init_error = o.init_error_px * size.width / 1920.0;
    PairBenchRow row;
    row.size = size;
    std::vector<double> ours_err, ecc_err;
    KltOptions klt;
    PreprocessOptions pre;
    pre.levels = klt.levels;
    for (int k = 0; k < o.pairs; ++k) {
      const cv::Mat tile_i = scan.RenderFrame(size_t(k));
      const cv::Mat tile_j = scan.RenderFrame(size_t(k + 1));
      const Affine2 truth = scan.true_pose(size_t(k)).Inverse() * scan.true_pose(size_t(k + 1));
      const double r = init_error * std::sqrt(unit(rng)), phi = unit(rng) * 2 * M_PI;
      const Affine2 init = Affine2::Translation(truth.tx + r * std::cos(phi), truth.ty + r * std::sin(phi));

      const auto t0 = std::chrono::steady_clock::now();
      auto fi = PrepareFrame(tile_i, cv::Mat(), pre);
      const auto tp = std::chrono::steady_clock::now();
      row.prepare_ms += Ms(t0, tp);
      auto fj = PrepareFrame(tile_j, cv::Mat(), pre);
      if (!fi.ok()) return fi.error();
      if (!fj.ok()) return fj.error();
      const KltResult res = RegisterPair(*fi, *fj, init, klt);
      const auto t1 = std::chrono::steady_clock::now();
      row.ours_ms += Ms(t0, t1);
      const double e = MaxGridDisplacement(res.T, truth, size.width, size.height);
      ours_err.push_back(e);
      row.ours_accepted += res.success;
      row.ours_right += e < 1.0;

      if (o.ecc) {
        const auto e0 = std::chrono::steady_clock::now();
        const Affine2 w = EccFromStart(tile_i, tile_j, init);
        const auto e1 = std::chrono::steady_clock::now();
        row.ecc_ms += Ms(e0, e1);
        const double ee = MaxGridDisplacement(w, truth, size.width, size.height);
        ecc_err.push_back(ee);
        row.ecc_right += ee < 1.0;
      }
      ++row.pairs;
    }
    row.ours_ms /= std::max(1, row.pairs);
    row.ecc_ms /= std::max(1, row.pairs);
    row.prepare_ms /= std::max(1, row.pairs);
    row.ours_median_error_px = Median(ours_err);
    row.ecc_median_error_px = Median(ecc_err);
    rows.push_back(row);
  }
  return rows;
}

std::string FormatPairBench(const std::vector<PairBenchRow>& rows) {
  std::ostringstream o;
  char buf[256];
  std::snprintf(buf, sizeof buf, "%-10s %5s %8s %9s %8s %7s %9s %12s %12s %9s %9s\n", "size", "pairs", "ours_ms",
                "in_scan", "ecc_ms", "ratio", "ratio_in", "ours_med_px", "ecc_med_px", "ours_ok", "ecc_ok");
  o << buf;
  for (const auto& r : rows) {
    std::snprintf(buf, sizeof buf, "%4dx%-5d %5d %8.1f %9.1f %8.1f %6.1fx %8.1fx %12.4f %12.4f %6d/%-2d %6d/%-2d\n",
                  r.size.width, r.size.height, r.pairs, r.ours_ms, r.InScanMs(), r.ecc_ms, r.Ratio(), r.InScanRatio(),
                  r.ours_median_error_px, r.ecc_median_error_px, r.ours_right, r.pairs, r.ecc_right, r.pairs);
    o << buf;
  }
  o << "(ms per pair, single thread, one run. ours_ms: an isolated pair, preparing both frames (contrast\n"
       " normalisation, pyramid, gradients) and registering; in_scan: the same inside a scan, where each frame\n"
       " is prepared once for all its pairs, so a pair costs one preparation; ok: within 1 px over a 3x3 grid)\n";
  return o.str();
}

}  // namespace combwatch::bench
