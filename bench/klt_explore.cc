// Developer tool: runs the KLT (and ECC) on BeesBook tile pairs and prints
// per-pair outcomes, to study the acceptance statistics.
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>

#include <opencv2/video/tracking.hpp>

#include "bench/static_camera_tiles.h"
#include "core/registration/klt.h"

using namespace combwatch;

int main(int argc, char** argv) {
  if (argc < 3) { std::fprintf(stderr, "usage: klt_explore DIR PREFIX [count] [init_err] [robust 0/1] [ecc]\n"); return 2; }
  auto frames = bench::LoadBeesbookFrames(argv[1], argv[2]);
  if (!frames.ok()) { std::fprintf(stderr, "%s\n", frames.error().message.c_str()); return 1; }
  const int count = argc > 3 ? std::atoi(argv[3]) : 50;
  bench::TilePairOptions po;
  if (argc > 4) po.init_error_px = std::atof(argv[4]);
  KltOptions ko;
  if (argc > 5) ko.robust = std::atoi(argv[5]) != 0;
  if (argc > 7) ko.levels = std::atoi(argv[7]);
  const bool ecc = argc > 6 && std::atoi(argv[6]) != 0;
  auto pairs = bench::MakeTilePairs(*frames, count, po);
  PreprocessOptions pp;
  int right = 0, accepted = 0, accepted_wrong = 0, ecc_right = 0;
  double t_klt = 0, t_ecc = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    const auto& p = pairs[k];
    auto t0 = std::chrono::steady_clock::now();
    auto fi = PrepareFrame(p.tile_i, cv::Mat(), pp);
    auto fj = PrepareFrame(p.tile_j, cv::Mat(), pp);
    KltResult r = RegisterPair(*fi, *fj, p.init, ko);
    auto t1 = std::chrono::steady_clock::now();
    t_klt += std::chrono::duration<double, std::milli>(t1 - t0).count();
    const double err = MaxGridDisplacement(r.T, p.truth, po.width, po.height);
    double restart = 0;
    if (r.success && getenv("RESTART")) {
      const double dd = atof(getenv("RESTART"));
      for (int q = 0; q < 4; ++q) {
        Affine2 t2 = r.T; t2.tx += (q & 1 ? dd : -dd); t2.ty += (q & 2 ? dd : -dd);
        KltResult r2 = RegisterPair(*fi, *fj, t2, ko);
        restart = std::max(restart, MaxGridDisplacement(r2.T, r.T, po.width, po.height));
      }
      std::printf("restart=%.3f ", restart);
    }
    const bool ok = err < 1.0;
    right += ok;
    accepted += r.success;
    accepted_wrong += r.success && !ok;
    double eerr = -1;
    if (ecc) {
      cv::Mat warp = (cv::Mat_<float>(2, 3) << 1, 0, -p.init.tx, 0, 1, -p.init.ty);  // template i, input j: x_j = W x_i
      auto e0 = std::chrono::steady_clock::now();
      try {
        cv::findTransformECC(p.tile_i, p.tile_j, warp, cv::MOTION_AFFINE,
                             cv::TermCriteria(cv::TermCriteria::COUNT | cv::TermCriteria::EPS, 50, 1e-4), cv::noArray(), 5);
      } catch (const cv::Exception&) {}
      auto e1 = std::chrono::steady_clock::now();
      t_ecc += std::chrono::duration<double, std::milli>(e1 - e0).count();
      Affine2 w{warp.at<float>(0, 0), warp.at<float>(0, 1), warp.at<float>(0, 2), warp.at<float>(1, 0), warp.at<float>(1, 1), warp.at<float>(1, 2)};
      eerr = MaxGridDisplacement(w.Inverse(), p.truth, po.width, po.height);
      ecc_right += eerr < 1.0;
    }
    { double cx, cy, tx, ty; r.T.Apply(480, 270, &cx, &cy); p.truth.Apply(480, 270, &tx, &ty); std::printf("ctr=%.3f aff=%.4f ", std::hypot(cx - tx, cy - ty), r.T.AffineDeviation()); }
    std::printf("%3zu f%d-f%d err=%7.3f ok=%d succ=%d conv=%d it=%2d eg=%.3f inl=%.3f ov=%.2f px=%d ecc=%.3f %s\n", k, p.frame_i,
                p.frame_j, err, ok, r.success, r.converged, r.iterations, r.e_grad, r.inlier_share, r.overlap_share,
                r.pixels, eerr, r.failure.c_str());
  }
  std::printf("pairs=%zu right=%d accepted=%d accepted_wrong=%d ecc_right=%d klt_ms=%.1f ecc_ms=%.1f\n", pairs.size(), right,
              accepted, accepted_wrong, ecc_right, t_klt / pairs.size(), ecc ? t_ecc / pairs.size() : 0.0);
}
