// Developer tool: the KLT alone (no row check) and the ECC baseline on random
// tile pairs cut from the static-camera BeesBook frames, one line per pair,
// to study the acceptance statistics on real bees.
//   klt_explore DIR PREFIX [count] [init_error_px] [robust 0/1] [ecc 0/1] [levels] [translation_first 0/1]
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>

#include "sim/fixtures/pair_bench.h"
#include "sim/fixtures/static_camera_tiles.h"
#include "core/registration/klt.h"

using namespace combwatch;

int main(int argc, char** argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: klt_explore DIR PREFIX [count] [init_error_px] [robust 0/1] [ecc 0/1] [levels] [translation_first 0/1]\n");
    return 2;
  }
  auto frames = bench::LoadBeesbookFrames(argv[1], argv[2]);
  if (!frames.ok()) {
    std::fprintf(stderr, "%s\n", frames.error().message.c_str());
    return 1;
  }
  const int count = argc > 3 ? std::atoi(argv[3]) : 50;
  bench::TilePairOptions po;
  if (argc > 4) po.init_error_px = std::atof(argv[4]);
  KltOptions ko;
  if (argc > 5) ko.robust = std::atoi(argv[5]) != 0;
  const bool ecc = argc > 6 && std::atoi(argv[6]) != 0;
  if (argc > 7) ko.levels = std::atoi(argv[7]);
  if (argc > 8) ko.translation_first = std::atoi(argv[8]) != 0;
  PreprocessOptions pp;
  pp.levels = ko.levels;
  const auto pairs = bench::MakeTilePairs(*frames, count, po);
  auto ms = [](auto a, auto b) { return std::chrono::duration<double, std::milli>(b - a).count(); };
  int right = 0, accepted = 0, accepted_wrong = 0, ecc_right = 0;
  double t_klt = 0, t_ecc = 0;
  for (size_t k = 0; k < pairs.size(); ++k) {
    const auto& p = pairs[k];
    const auto t0 = std::chrono::steady_clock::now();
    auto fi = PrepareFrame(p.tile_i, cv::Mat(), pp);
    auto fj = PrepareFrame(p.tile_j, cv::Mat(), pp);
    if (!fi.ok() || !fj.ok()) return 1;
    const KltResult r = RegisterPair(*fi, *fj, p.init, ko);
    t_klt += ms(t0, std::chrono::steady_clock::now());
    const double err = MaxGridDisplacement(r.T, p.truth, po.width, po.height);
    right += err < 1.0;
    accepted += r.success;
    accepted_wrong += r.success && err >= 1.0;
    double ecc_err = -1;
    if (ecc) {
      const auto e0 = std::chrono::steady_clock::now();
      const Affine2 w = bench::EccFromStart(p.tile_i, p.tile_j, p.init);
      t_ecc += ms(e0, std::chrono::steady_clock::now());
      ecc_err = MaxGridDisplacement(w, p.truth, po.width, po.height);
      ecc_right += ecc_err < 1.0;
    }
    std::printf("%3zu f%d-f%d err=%7.3f ok=%d succ=%d conv=%d it=%2d eg=%.3f inl=%.3f chg=%.3f pred=%.3f ecc=%.3f %s\n",
                k, p.frame_i, p.frame_j, err, err < 1.0, r.success, r.converged, r.iterations, r.e_grad,
                r.inlier_share, r.changed_share, r.predicted_error_px, ecc_err, r.failure.c_str());
  }
  std::printf("pairs=%zu right=%d accepted=%d accepted_wrong=%d ecc_right=%d klt_ms=%.1f ecc_ms=%.1f\n", pairs.size(),
              right, accepted, accepted_wrong, ecc_right, t_klt / pairs.size(), ecc ? t_ecc / pairs.size() : 0.0);
}
