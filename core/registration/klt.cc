#include "core/registration/klt.h"

#include "core/registration/row_interval.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstring>
#include <optional>
#include <vector>

#include <Eigen/Dense>

namespace combwatch {

bool KltOptions::IsValid(std::string* error) const {
  if (levels < 1 || levels > 8) { *error = "levels must be in 1..8"; return false; }
  if (max_iterations < 1 || max_iterations > 10000) { *error = "max_iterations must be in 1..10000"; return false; }
  if (!(convergence_px > 0)) { *error = "convergence_px must be > 0"; return false; }
  if (!(max_e_grad > 0)) { *error = "max_e_grad must be > 0"; return false; }
  if (min_inlier_share < 0 || min_inlier_share >= 1) { *error = "min_inlier_share must be in [0, 1)"; return false; }
  if (min_unchanged_share < 0 || min_unchanged_share >= 1) { *error = "min_unchanged_share must be in [0, 1)"; return false; }
  if (!(max_predicted_error_px > 0)) { *error = "max_predicted_error_px must be > 0"; return false; }
  if (cluster_px < 4 || cluster_px > 4096) { *error = "cluster_px must be in 4..4096"; return false; }
  if (block_px < 4 || block_px > 256) { *error = "block_px must be in 4..256"; return false; }
  if (max_pixels_per_level < 1000) { *error = "max_pixels_per_level must be >= 1000"; return false; }
  if (overlap_margin_px < 0) { *error = "overlap_margin_px must be >= 0"; return false; }
  return true;
}

namespace {

// Level-l version of a level-0 transform: coordinates scale by s = 2^-l.
Affine2 ToLevel(const Affine2& t, double s) { return {t.a, t.b, t.tx * s, t.c, t.d, t.ty * s}; }
Affine2 FromLevel(const Affine2& t, double s) { return {t.a, t.b, t.tx / s, t.c, t.d, t.ty / s}; }

inline bool Bilinear(const cv::Mat& img, float x, float y, float* out) {
  if (!(x >= 0.f && y >= 0.f && x < float(img.cols - 1) && y < float(img.rows - 1))) return false;
  const int x0 = int(x), y0 = int(y);
  const float fx = x - float(x0), fy = y - float(y0);
  const float* r0 = img.ptr<float>(y0) + x0;
  const float* r1 = r0 + img.step1();
  const float top = r0[0] + fx * (r0[1] - r0[0]);
  const float bottom = r1[0] + fx * (r1[1] - r1[0]);
  *out = top + fy * (bottom - top);
  return true;
}

// Template samples of one level, structure of arrays so the accumulation loop
// runs over contiguous floats.
struct Samples {
  std::vector<float> x, y;     // template pixel, level coordinates
  std::vector<float> xc, yc;   // the same, centred on the template overlap centre
  std::vector<float> tmpl, gx, gy;
  std::vector<float> prior;    // min(w_j, w_i o T_init); 1 without weight maps
  std::vector<int32_t> block;  // robust-weight block index
  std::vector<float> e;        // residual of the current iterate
  std::vector<float> w;        // combined weight of the current iterate
  std::vector<float> robust;   // robust factor (block x pixel) from the last weight refresh
  double cx = 0, cy = 0;
  int blocks_x = 0, blocks_y = 0, block_size = 0;
  size_t size() const { return x.size(); }
};

// Picks template pixels inside the predicted overlap: all with some gradient
// when they fit the budget, else the strongest gradient in each g x g cell,
// which keeps them spread over the overlap (bees are high-contrast and would
// otherwise take the whole budget).
Samples SelectSamples(const PyramidLevel& tj, const PyramidLevel& li, const Affine2& t_level, const KltOptions& o,
                      double scale) {
  Samples s;
  const int w = tj.image.cols, h = tj.image.rows;
  const double margin = std::max(1.0, o.overlap_margin_px * scale);
  // Overlap pixel count to size the grid.
  std::vector<int> row_u0(h), row_u1(h);
  size_t inside = 0;
  for (int v = 0; v < h; ++v) {
    if (!RowInterval(t_level, v, w, margin, li.image.cols - 1 - margin, margin, li.image.rows - 1 - margin, &row_u0[v],
                     &row_u1[v])) {
      row_u0[v] = 1;
      row_u1[v] = 0;
    }
    inside += size_t(std::max(0, row_u1[v] - row_u0[v] + 1));
  }
  int g = 1;
  // Coarse levels only bring the estimate into the fine level's basin: a
  // quarter of the budget is plenty there.
  const size_t budget = scale < 1.0 ? size_t(o.max_pixels_per_level) / 4 : size_t(o.max_pixels_per_level);
  while (inside / size_t(g * g) > budget) ++g;
  const float min_grad = 1e-4f;

  s.block_size = std::max(4, int(std::lround(o.block_px * scale)));
  s.blocks_x = (w + s.block_size - 1) / s.block_size;
  s.blocks_y = (h + s.block_size - 1) / s.block_size;
  const size_t reserve = std::min(inside / size_t(g * g) + 16, size_t(w) * h);
  for (auto* vec : {&s.x, &s.y, &s.tmpl, &s.gx, &s.gy, &s.prior}) vec->reserve(reserve);
  s.block.reserve(reserve);

  const bool has_w = !tj.weight.empty() && !li.weight.empty();
  auto add = [&](int u, int v) {
    float prior = 1.f;
    if (has_w) {
      double xi, yi;
      t_level.Apply(u, v, &xi, &yi);
      float wi = 0.f;
      if (!Bilinear(li.weight, float(xi), float(yi), &wi)) return;
      prior = std::min(tj.weight.at<float>(v, u), wi);
      if (prior <= 1e-4f) return;
    }
    s.x.push_back(float(u));
    s.y.push_back(float(v));
    s.tmpl.push_back(tj.image.at<float>(v, u));
    s.gx.push_back(tj.gx.at<float>(v, u));
    s.gy.push_back(tj.gy.at<float>(v, u));
    s.prior.push_back(prior);
    s.block.push_back((v / s.block_size) * s.blocks_x + u / s.block_size);
  };
  // The strongest |gx| + |gy| of each g x g cell, the first one in row-major
  // order on ties. A non-negative float orders like its bit pattern, so the
  // key (bits << 32 | ~u) makes the maximum of a cell's row a branchless
  // reduction; rows merge with a strict comparison (the earlier row wins).
  const int cells = (w + g - 1) / g;
  std::vector<uint64_t> row_key(static_cast<size_t>(cells)), band_key(static_cast<size_t>(cells));
  std::vector<int> band_v(static_cast<size_t>(cells));
  uint32_t min_bits;
  std::memcpy(&min_bits, &min_grad, sizeof min_bits);
  for (int v0 = 0; v0 < h; v0 += g) {
    std::fill(band_key.begin(), band_key.end(), uint64_t(0));
    for (int v = v0; v < std::min(v0 + g, h); ++v) {
      const int ub = row_u0[v], ue = row_u1[v] + 1;
      if (ue <= ub) continue;
      const float* gxr = tj.gx.ptr<float>(v);
      const float* gyr = tj.gy.ptr<float>(v);
      for (int cell = ub / g; cell * g < ue; ++cell) {
        const int begin = std::max(ub, cell * g), end = std::min(ue, (cell + 1) * g);
        uint64_t best = 0;
        for (int u = begin; u < end; ++u) {
          const float m = std::abs(gxr[u]) + std::abs(gyr[u]);
          uint32_t bits;
          std::memcpy(&bits, &m, sizeof bits);
          const uint64_t key = (uint64_t(bits) << 32) | uint32_t(~uint32_t(u));
          best = std::max(best, key);
        }
        if (best > band_key[size_t(cell)]) {
          band_key[size_t(cell)] = best;
          band_v[size_t(cell)] = v;
        }
      }
    }
    for (int cell = 0; cell < cells; ++cell) {
      const uint64_t key = band_key[size_t(cell)];
      if (uint32_t(key >> 32) <= min_bits) continue;  // no pixel above min_grad
      add(int(~uint32_t(key)), band_v[size_t(cell)]);
    }
  }
  double sx = 0, sy = 0;
  for (size_t k = 0; k < s.size(); ++k) { sx += s.x[k]; sy += s.y[k]; }
  if (!s.x.empty()) { s.cx = sx / s.size(); s.cy = sy / s.size(); }
  s.xc.resize(s.size());
  s.yc.resize(s.size());
  for (size_t k = 0; k < s.size(); ++k) {
    s.xc[k] = float(s.x[k] - s.cx);
    s.yc[k] = float(s.y[k] - s.cy);
  }
  s.e.assign(s.size(), 0.f);
  s.w.assign(s.size(), 0.f);
  s.robust.assign(s.size(), 1.f);
  return s;
}

enum class Stage { kLeastSquares, kHuber, kTukey };

struct IterationStats {
  double inlier_share = 1.0;  // share of valid samples kept by the block weights (Tukey stage)
  double changed_share = 0.0; // share of valid samples in blocks whose content changed
  size_t valid = 0;
};

// A block's content changed (a bee came, went or moved) when its residual is
// a large part of its own contrast: aligned comb leaves a residual of a few
// percent of the local contrast, a bee that moved one of order one.
constexpr float kChangedResidualToContrast = 0.5f;

// Residuals for the current iterate, then weights. Returns the statistics of
// the weighting. `block_weight` receives the weight of every block.
// With refresh false the robust factors of the last refresh are kept: IRLS
// that re-weights every iteration converges only linearly, while
// Gauss-Newton between refreshes converges fast.
IterationStats ComputeResidualsAndWeights(Samples& s, const cv::Mat& input, const Affine2& t, double gain,
                                          double bias, Stage stage, bool refresh, std::vector<float>& block_weight,
                                          IterationStats last) {
  const size_t n = s.size();
  const int nb = s.blocks_x * s.blocks_y;
  // Block statistics feed the changed share and the weights, so iterations
  // that keep the last weights skip them.
  const bool keep_weights = stage != Stage::kLeastSquares && !refresh;
  std::vector<double> sum_e2, sum_t, sum_t2;
  std::vector<int> count;
  if (!keep_weights) {
    sum_e2.assign(nb, 0.0);
    sum_t.assign(nb, 0.0);
    sum_t2.assign(nb, 0.0);
    count.assign(nb, 0);
  }
  const float a = float(t.a), b = float(t.b), tx = float(t.tx), c = float(t.c), d = float(t.d), ty = float(t.ty);
  const float inv_gain = float(1.0 / gain), fbias = float(bias);
  IterationStats st;
  // Samples come in rows, so consecutive ones share a block: its sums are
  // carried in registers over the run and written once (through memory every
  // sample would wait for the previous one's store).
  int32_t run_block = -1;
  double run_e2 = 0, run_t = 0, run_t2 = 0;
  int run_count = 0;
  auto flush = [&]() {
    if (run_block < 0) return;
    sum_e2[run_block] += run_e2;
    sum_t[run_block] += run_t;
    sum_t2[run_block] += run_t2;
    count[run_block] += run_count;
    run_e2 = run_t = run_t2 = 0;
    run_count = 0;
  };
  const float* x = s.x.data();
  const float* y = s.y.data();
  const float* tmpl = s.tmpl.data();
  const size_t step = input.step1();
  const float* pixels = input.ptr<float>();
  const float max_x = float(input.cols - 1), max_y = float(input.rows - 1);
  for (size_t k = 0; k < n; ++k) {
    const float xi = a * x[k] + b * y[k] + tx;
    const float yi = c * x[k] + d * y[k] + ty;
    if (!(xi >= 0.f && yi >= 0.f && xi < max_x && yi < max_y)) {
      s.w[k] = 0.f;
      s.e[k] = 0.f;
      continue;
    }
    const int x0 = int(xi), y0 = int(yi);
    const float fx = xi - float(x0), fy = yi - float(y0);
    const float* r0 = pixels + size_t(y0) * step + size_t(x0);
    const float* r1 = r0 + step;
    const float top = r0[0] + fx * (r0[1] - r0[0]);
    const float bottom = r1[0] + fx * (r1[1] - r1[0]);
    const float val = top + fy * (bottom - top);
    const float e = (val - fbias) * inv_gain - tmpl[k];
    s.e[k] = e;
    s.w[k] = s.prior[k];
    ++st.valid;
    if (keep_weights) continue;
    const int32_t bk = s.block[k];
    if (bk != run_block) {
      flush();
      run_block = bk;
    }
    run_e2 += double(e) * e;
    run_t += tmpl[k];
    run_t2 += double(tmpl[k]) * tmpl[k];
    ++run_count;
  }
  if (!keep_weights) flush();
  if (keep_weights) {
    for (size_t k = 0; k < n; ++k) s.w[k] *= s.robust[k];
    last.valid = st.valid;
    return last;
  }
  // Block RMS residuals (-1: too few samples to judge the block).
  constexpr int kMinBlockCount = 8;
  std::vector<float> rms(nb, -1.f);
  std::vector<float> valid_rms;
  valid_rms.reserve(nb);
  size_t changed = 0, counted = 0;
  for (int bi = 0; bi < nb; ++bi) {
    if (count[bi] < kMinBlockCount) continue;
    const double rms_b = std::sqrt(sum_e2[bi] / count[bi]);
    rms[bi] = float(rms_b);
    valid_rms.push_back(rms[bi]);
    const double mean = sum_t[bi] / count[bi];
    const double contrast = std::sqrt(std::max(sum_t2[bi] / count[bi] - mean * mean, 0.0));
    counted += count[bi];
    if (rms_b > kChangedResidualToContrast * std::max(contrast, 2.0 / 255.0)) changed += count[bi];
  }
  st.changed_share = counted ? double(changed) / double(counted) : 0.0;
  block_weight.assign(nb, 1.f);
  if (stage == Stage::kLeastSquares || st.valid == 0 || valid_rms.empty()) return st;

  // The robust scale of the block residuals: a low quantile, since bees may
  // cover most of the overlap; floored at sensor-noise level.
  const size_t q = valid_rms.size() / 4;
  std::nth_element(valid_rms.begin(), valid_rms.begin() + q, valid_rms.end());
  const float sigma = std::max(valid_rms[q], 2.0f / 255.0f);
  // Tukey with c = 2 sigma_q25 keeps blocks up to twice the typical good
  // block; Huber with the same knee bounds the pull of the rest while
  // converging. (On BeesBook pairs c = 3 let slightly more moving-bee texture
  // in: 58/60 right against 59/60 with c = 2.)
  const float knee = 2.0f * sigma;
  size_t kept = 0, total = 0;
  for (int bi = 0; bi < nb; ++bi) {
    if (rms[bi] < 0) { block_weight[bi] = 0.f; continue; }
    float wb;
    if (stage == Stage::kHuber) {
      wb = rms[bi] <= knee ? 1.f : knee / rms[bi];
    } else {
      const float r = rms[bi] / knee;
      wb = r < 1.f ? (1.f - r * r) * (1.f - r * r) : 0.f;
    }
    block_weight[bi] = wb;
    total += count[bi];
    kept += size_t(double(count[bi]) * wb + 0.5);
  }
  st.inlier_share = total ? double(kept) / double(total) : 0.0;
  // Pixel-level Huber on top: a bright tag edge inside a good block.
  const float pixel_knee = 3.0f * sigma;
  for (size_t k = 0; k < n; ++k) {
    const float ae = std::abs(s.e[k]);
    const float wp = ae <= pixel_knee ? 1.f : pixel_knee / ae;
    s.robust[k] = block_weight[s.block[k]] * wp;
    s.w[k] *= s.robust[k];
  }
  return st;
}

// Gauss-Newton normal equations of the IC step, in the centred parameters
// p = (a-1, c, b, d-1, tx, ty) of Baker & Matthews' warp.
// Weighted sums over the samples besides the normal equations: the
// photometric moments of template t and observation r = e + t, and the
// weighted residual energy for the estimate's uncertainty.
struct WeightedSums {
  double w = 0, t = 0, tt = 0, r = 0, rr = 0, ee = 0;
};

void Accumulate(const Samples& s, Eigen::Matrix<double, 6, 6>* H, Eigen::Matrix<double, 6, 1>* g,
                WeightedSums* sums) {
  const size_t n = s.size();
  constexpr size_t kChunk = 4096;  // float partial sums, double totals
  H->setZero();
  g->setZero();
  *sums = WeightedSums{};
  const float* xc = s.xc.data();
  const float* yc = s.yc.data();
  const float* gx = s.gx.data();
  const float* gy = s.gy.data();
  const float* w = s.w.data();
  const float* e = s.e.data();
  const float* tm = s.tmpl.data();
  for (size_t start = 0; start < n; start += kChunk) {
    const size_t end = std::min(n, start + kChunk);
    float h00 = 0, h01 = 0, h02 = 0, h03 = 0, h04 = 0, h05 = 0, h11 = 0, h12 = 0, h13 = 0, h14 = 0, h15 = 0, h22 = 0,
          h23 = 0, h24 = 0, h25 = 0, h33 = 0, h34 = 0, h35 = 0, h44 = 0, h45 = 0, h55 = 0;
    float g0 = 0, g1 = 0, g2 = 0, g3 = 0, g4 = 0, g5 = 0;
    float sw = 0, st = 0, stt = 0, sr = 0, srr = 0, see = 0;
#pragma omp simd reduction(+ : h00, h01, h02, h03, h04, h05, h11, h12, h13, h14, h15, h22, h23, h24, h25, h33, h34, \
                           h35, h44, h45, h55, g0, g1, g2, g3, g4, g5, sw, st, stt, sr, srr, see)
    for (size_t k = start; k < end; ++k) {
      const float wk = w[k];
      const float s0 = gx[k] * xc[k], s1 = gy[k] * xc[k], s2 = gx[k] * yc[k], s3 = gy[k] * yc[k], s4 = gx[k],
                  s5 = gy[k];
      const float ws0 = wk * s0, ws1 = wk * s1, ws2 = wk * s2, ws3 = wk * s3, ws4 = wk * s4, ws5 = wk * s5;
      h00 += ws0 * s0; h01 += ws0 * s1; h02 += ws0 * s2; h03 += ws0 * s3; h04 += ws0 * s4; h05 += ws0 * s5;
      h11 += ws1 * s1; h12 += ws1 * s2; h13 += ws1 * s3; h14 += ws1 * s4; h15 += ws1 * s5;
      h22 += ws2 * s2; h23 += ws2 * s3; h24 += ws2 * s4; h25 += ws2 * s5;
      h33 += ws3 * s3; h34 += ws3 * s4; h35 += ws3 * s5;
      h44 += ws4 * s4; h45 += ws4 * s5;
      h55 += ws5 * s5;
      const float ek = e[k];
      g0 += ws0 * ek; g1 += ws1 * ek; g2 += ws2 * ek; g3 += ws3 * ek; g4 += ws4 * ek; g5 += ws5 * ek;
      // Photometric regression of the observed value (e + t) on the template t.
      const float obs = ek + tm[k];
      sw += wk; st += wk * tm[k]; stt += wk * tm[k] * tm[k]; sr += wk * obs; srr += wk * obs * obs;
      see += wk * ek * ek;
    }
    const float hv[21] = {h00, h01, h02, h03, h04, h05, h11, h12, h13, h14, h15,
                          h22, h23, h24, h25, h33, h34, h35, h44, h45, h55};
    int idx = 0;
    for (int r = 0; r < 6; ++r)
      for (int cidx = r; cidx < 6; ++cidx) (*H)(r, cidx) += hv[idx++];
    (*g)(0) += g0; (*g)(1) += g1; (*g)(2) += g2; (*g)(3) += g3; (*g)(4) += g4; (*g)(5) += g5;
    sums->w += sw; sums->t += st; sums->tt += stt; sums->r += sr; sums->rr += srr; sums->ee += see;
  }
  for (int r = 0; r < 6; ++r)
    for (int cidx = 0; cidx < r; ++cidx) (*H)(r, cidx) = (*H)(cidx, r);
}

// The centred update warp D(p) as an Affine2 in template level coordinates:
// x -> C D C^-1 x with C the translation to the centre.
Affine2 UpdateWarp(const Eigen::Matrix<double, 6, 1>& p, double cx, double cy) {
  const Affine2 dc{1 + p(0), p(2), p(4), p(1), 1 + p(3), p(5)};
  return Affine2::Translation(cx, cy) * dc * Affine2::Translation(-cx, -cy);
}

double CornerMotion(const Affine2& dw, int w, int h) {
  double m = 0;
  for (int k = 0; k < 4; ++k) {
    const double u = (k & 1) ? w - 1 : 0, v = (k & 2) ? h - 1 : 0;
    double x, y;
    dw.Apply(u, v, &x, &y);
    m = std::max(m, std::hypot(x - u, y - v));
  }
  return m;
}

struct GradErrorSums {
  double num = 0, den = 0;
  double pixels = 0, weight = 0;
};

// E_grad sums over the overlap at level 0, on a lattice of stride
// GradErrorStride: a mean needs no more than about 2^18 points (stride 2 up
// to 1200x675, 3 at 1920x1080, where stride 2 read 518k points per pair).
int GradErrorStride(int w, int h) {
  constexpr double kPoints = 262144;
  return std::max(2, int(std::ceil(std::sqrt(double(w) * double(h) / kPoints))));
}

GradErrorSums GradErrorOver(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& t,
                            const std::vector<float>* block_weight, int block_size, int blocks_x) {
  GradErrorSums s;
  const cv::Mat& gi = fi.grad_mag;
  const cv::Mat& gj = fj.grad_mag;
  const bool has_w = fi.has_weight() && fj.has_weight();
  const cv::Mat& wi = fi.levels[0].weight;
  const cv::Mat& wj = fj.levels[0].weight;
  const int stride = GradErrorStride(gj.cols, gj.rows);
  for (int v = 0; v < gj.rows; v += stride) {
    const float* gjr = gj.ptr<float>(v);
    for (int u = 0; u < gj.cols; u += stride) {
      const float xi = float(t.a * u + t.b * v + t.tx), yi = float(t.c * u + t.d * v + t.ty);
      float gval;
      if (!Bilinear(gi, xi, yi, &gval)) continue;
      s.pixels += 1;
      float w = 1.f;
      if (has_w) {
        float wiv = 0.f;
        Bilinear(wi, xi, yi, &wiv);
        w = std::min(wj.at<float>(v, u), wiv);
      }
      if (block_weight) w *= (*block_weight)[(v / block_size) * blocks_x + u / block_size];
      if (w <= 0.f) continue;
      s.weight += w;
      s.num += w * std::abs(gval - gjr[u]);
      s.den += w * (gval + gjr[u]);
    }
  }
  return s;
}

// Two standard deviations of the worst displacement over the 3x3 grid of the
// frame, for a covariance of p = (a-1, c, b, d-1, tx, ty) about (cx, cy).
double PredictedErrorOf(const Eigen::Matrix<double, 6, 6>& cov, double cx, double cy, int w, int h) {
  double worst = 0;
  for (int gy = 0; gy < 3; ++gy) {
    for (int gx = 0; gx < 3; ++gx) {
      const double u = 0.5 * gx * (w - 1) - cx, v = 0.5 * gy * (h - 1) - cy;
      // p = (a-1, c, b, d-1, tx, ty): dx = p0 u + p2 v + p4, dy = p1 u + p3 v + p5.
      Eigen::Matrix<double, 6, 1> jx, jy;
      jx << u, 0, v, 0, 1, 0;
      jy << 0, u, 0, v, 0, 1;
      worst = std::max(worst, double(jx.transpose() * cov * jx) + double(jy.transpose() * cov * jy));
    }
  }
  return 2.0 * std::sqrt(worst);
}

// H^-1 of the final normal equations; nullopt when they are degenerate.
// With dof 2 only the translation is free: the inverse of its 2x2 block,
// zero elsewhere, so every figure derived from it is the translation model's.
std::optional<Eigen::Matrix<double, 6, 6>> InverseNormal(const Eigen::Matrix<double, 6, 6>& H, int dof = 6) {
  if (dof == 2) {
    const Eigen::Matrix2d h = H.bottomRightCorner<2, 2>();
    if (!(h.diagonal().minCoeff() > 0) || !(h.determinant() > 0)) return std::nullopt;
    Eigen::Matrix<double, 6, 6> inv = Eigen::Matrix<double, 6, 6>::Zero();
    inv.bottomRightCorner<2, 2>() = h.inverse();
    return inv;
  }
  Eigen::LDLT<Eigen::Matrix<double, 6, 6>> ldlt(H);
  if (ldlt.info() != Eigen::Success || !(H.diagonal().minCoeff() > 0)) return std::nullopt;
  return ldlt.solve(Eigen::Matrix<double, 6, 6>::Identity());
}

// The textbook figure: sigma^2 H^-1 with the weighted residual variance.
double TextbookPredictedError(const Eigen::Matrix<double, 6, 6>& H, double sigma2, double cx, double cy, int w,
                              int h, int dof) {
  const auto hinv = InverseNormal(H, dof);
  return hinv ? PredictedErrorOf(sigma2 * *hinv, cx, cy, w, h) : 1e9;
}

// How far the estimate may be off anywhere on the frame: the cluster-robust
// (sandwich) covariance H^-1 (sum_c s_c s_c^T) H^-1 of the Gauss-Newton
// estimate, s_c = sum over cluster c of w e J, propagated to the frame's 3x3
// grid. Residuals that agree within a cluster (a bee that moved, half
// rejected, pulling the fit its way) count as one piece of evidence, not as
// hundreds of independent pixels; the textbook sigma^2 H^-1 assumes the
// latter and was 1.8x smaller at the median, 2.6x at the 90th percentile on
// right BeesBook pairs, and blind to the pairs the bees pulled (see
// max_predicted_error_px). Clusters are `cluster_px` squares of the template.
double SandwichPredictedError(const Samples& s, const Eigen::Matrix<double, 6, 6>& H, int cluster_px, int w, int h,
                              int dof) {
  const auto hinv = InverseNormal(H, dof);
  if (!hinv) return 1e9;
  const int per = std::max(1, cluster_px / std::max(1, s.block_size));
  const int cx_n = (s.blocks_x + per - 1) / per;
  const int cy_n = (s.blocks_y + per - 1) / per;
  std::vector<Eigen::Matrix<double, 6, 1>> score(size_t(cx_n) * size_t(cy_n), Eigen::Matrix<double, 6, 1>::Zero());
  for (size_t k = 0; k < s.size(); ++k) {
    if (!(s.w[k] > 0)) continue;
    const int b = s.block[k];
    const int c = ((b / s.blocks_x) / per) * cx_n + (b % s.blocks_x) / per;
    const double we = double(s.w[k]) * s.e[k];
    Eigen::Matrix<double, 6, 1> j;
    j << s.gx[k] * s.xc[k], s.gy[k] * s.xc[k], s.gx[k] * s.yc[k], s.gy[k] * s.yc[k], s.gx[k], s.gy[k];
    score[size_t(c)] += we * j;
  }
  Eigen::Matrix<double, 6, 6> meat = Eigen::Matrix<double, 6, 6>::Zero();
  for (const auto& sc : score) meat += sc * sc.transpose();
  return PredictedErrorOf(*hinv * meat * *hinv, s.cx, s.cy, w, h);
}

// Why the inputs cannot be registered ("" when they can).
std::string InputProblem(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& T_init,
                         const KltOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return "invalid options: " + why;
  if (int(fi.levels.size()) < options.levels || int(fj.levels.size()) < options.levels)
    return "frames prepared with fewer pyramid levels than the KLT uses";
  if (std::abs(T_init.Determinant()) < 1e-6) return "singular initial transform";
  return "";
}

// Photometric gain/bias for the next iteration: observed = gain' t + bias'
// in the current normalisation, composed with the previous one. The gain is
// the ratio of standard deviations, not the regression slope: the slope is
// attenuated towards 0 while the frames are still misaligned (0.67 on a sim
// pair 3 px off), and its slow recovery held the geometry back for 35
// iterations.
void UpdatePhotometric(const WeightedSums& sums, double* gain, double* bias) {
  const double sw = sums.w;
  if (!(sw > 0)) return;
  const double mt = sums.t / sw, mr = sums.r / sw;
  const double vt = sums.tt / sw - mt * mt, vr = sums.rr / sw - mr * mr;
  if (vt > 1e-8 && vr > 1e-8) {
    const double g_rel = std::clamp(std::sqrt(vr / vt), 0.5, 2.0);
    const double b_rel = mr - g_rel * mt;
    *bias = *bias + *gain * b_rel;
    *gain = std::clamp(*gain * g_rel, 0.25, 4.0);
  }
}

// The warp increment of one Gauss-Newton step on H dp = g; nullopt when the
// normal equations are degenerate or the step is not a usable warp.
// With dof 2 the step moves the translation alone.
std::optional<Affine2> GaussNewtonStep(const Eigen::Matrix<double, 6, 6>& H, const Eigen::Matrix<double, 6, 1>& g,
                                       double cx, double cy, int dof) {
  const auto hinv = InverseNormal(H, dof);
  if (!hinv) return std::nullopt;
  const Eigen::Matrix<double, 6, 1> dp = *hinv * g;
  if (!dp.allFinite()) return std::nullopt;
  const Affine2 dw = UpdateWarp(dp, cx, cy);
  if (std::abs(dw.Determinant()) < 1e-6) return std::nullopt;
  return dw;
}

// The acceptance rule on a finished estimate: "" = success, else the first
// test it fails.
// The criterion's tests but the determination: "" = aligned
// (KltResult::aligned), else the first it fails.
std::string AlignmentFailure(const KltResult& r, const KltOptions& options) {
  if (!r.converged)
    return r.iterations >= options.max_iterations ? "no convergence within the iteration budget"
                                                  : "diverged (degenerate normal equations or left the overlap)";
  if (r.iterations >= options.max_iterations) return "needed the whole iteration budget";
  if (!(r.e_grad < options.max_e_grad)) return "gradient error above threshold";
  if (r.inlier_share < options.min_inlier_share) return "too little of the overlap agrees (bees or a wrong match)";
  if (1.0 - r.changed_share < options.min_unchanged_share) return "too little unchanged comb in the overlap (bees)";
  return "";
}

std::string Verdict(const KltResult& r, const KltOptions& options) {
  std::string why = AlignmentFailure(r, options);
  if (why.empty() && !(r.predicted_error_px <= options.max_predicted_error_px))
    why = "poorly determined (usable pixels too few or in one place)";
  return why;
}

}  // namespace

double GradientError(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& T_ij) {
  const GradErrorSums s = GradErrorOver(fi, fj, T_ij, nullptr, 1, 1);
  return s.den > 0 ? s.num / s.den : 1.0;
}

KltResult RegisterPair(const PreparedFrame& fi, const PreparedFrame& fj, const Affine2& T_init,
                       const KltOptions& options) {
  KltResult result;
  result.T = T_init;
  if (std::string why = InputProblem(fi, fj, T_init, options); !why.empty()) {
    result.failure = why;
    return result;
  }

  Affine2 t = T_init;  // level-0 T_ij
  double gain = 1.0, bias = 0.0;
  int iterations = 0;
  bool converged_final = false;
  std::vector<float> block_weight;
  int final_block_size = 1, final_blocks_x = 1;
  double inlier_share = 1.0, changed_share = 0.0;
  Eigen::Matrix<double, 6, 6> final_H = Eigen::Matrix<double, 6, 6>::Zero();
  double final_sigma2 = 0;
  auto PredictedError = [&](const Samples& s, const Eigen::Matrix<double, 6, 6>& H, double sigma2, int dof) {
    return options.robust_covariance
               ? SandwichPredictedError(s, H, options.cluster_px, fj.width(), fj.height(), dof)
               : TextbookPredictedError(H, sigma2, s.cx, s.cy, fj.width(), fj.height(), dof);
  };

  for (int level = options.levels - 1; level >= 0; --level) {
    const PyramidLevel& lj = fj.levels[level];
    const PyramidLevel& li = fi.levels[level];
    const double scale = lj.scale;
    Affine2 tl = ToLevel(t, scale);
    Samples s = SelectSamples(lj, li, tl, options, scale);
    const double min_samples = std::max(64.0, options.min_overlap_px2 * scale * scale / 16.0);
    if (double(s.size()) < min_samples) {
      result.failure = "predicted overlap too small or without texture";
      result.T = t;
      result.iterations = iterations;
      return result;
    }
    if (level == 0) {
      result.pixels = int(s.size());
      final_block_size = s.block_size;
      final_blocks_x = s.blocks_x;
    }
    const double tolerance = options.convergence_px;
    // One stage of IRLS at this level, to convergence (true) or until the
    // budget ends or the step fails (false). dof 2 moves the translation only.
    // handover: a Huber stage that only has to bring the estimate into
    // Tukey's basin: with bee residuals down-weighted but not zero it is a
    // large-residual problem where Gauss-Newton converges linearly, so it
    // hands over at a half pixel; Tukey (bees at weight 0) converges fast.
    auto run_stage = [&](Stage stage, int dof, bool handover) {
      int stage_iteration = 0;
      IterationStats st;
      const double stage_tolerance = handover ? std::max(tolerance, 0.5) : tolerance;
      while (iterations < options.max_iterations) {
        ++iterations;
        // Weights are refreshed on the first two iterations of a stage and then
        // every third; a stage only ends on an iteration that refreshed them,
        // so the converged estimate is consistent with its own weights.
        const bool refresh = stage_iteration < 2 || stage_iteration % 3 == 0;
        ++stage_iteration;
        st = ComputeResidualsAndWeights(s, li.image, tl, gain, bias, stage, refresh, block_weight, st);
        if (stage == Stage::kTukey || !options.robust) inlier_share = st.inlier_share;
        if (level == 0) changed_share = st.changed_share;
        if (st.valid < 16) return false;
        Eigen::Matrix<double, 6, 6> H;
        Eigen::Matrix<double, 6, 1> g;
        WeightedSums sums;
        Accumulate(s, &H, &g, &sums);
        UpdatePhotometric(sums, &gain, &bias);
        if (level == 0) {  // for the uncertainty of the estimate
          final_H = H;
          final_sigma2 = sums.w > 0 ? sums.ee / sums.w : 0;
        }
        const std::optional<Affine2> dw = GaussNewtonStep(H, g, s.cx, s.cy, dof);
        if (!dw) return false;
        tl = tl * dw->Inverse();
        if (CornerMotion(*dw, lj.image.cols, lj.image.rows) < stage_tolerance) {
          if (refresh || stage == Stage::kLeastSquares) return true;
          stage_iteration = 0;  // converged under stale weights: refresh and confirm
        }
      }
      return false;
    };
    // Stages: robust runs Huber to convergence, then Tukey on the finest
    // level. Translation first (KltOptions::translation_first): Huber moves
    // the translation alone at every level, Tukey frees the affine part on
    // the finest; when that fit is not determined, Tukey runs again from the
    // Huber estimate with the translation alone, and that is the measurement.
    const bool translation_first = options.translation_first && options.robust;
    const int huber_dof = translation_first ? 2 : 6;
    bool level_converged = false;
    int final_dof = 6;
    std::optional<double> predicted;  // the finest level's, once computed
    if (!options.robust) {
      level_converged = run_stage(Stage::kLeastSquares, 6, false);
    } else if (level > 0) {
      level_converged = run_stage(Stage::kHuber, huber_dof, false);
    } else {
      level_converged = run_stage(Stage::kHuber, huber_dof, true);
      if (level_converged) {
        const Affine2 huber_tl = tl;
        const double huber_gain = gain, huber_bias = bias;
        const std::vector<float> huber_weights = block_weight;
        const int huber_iterations = iterations;
        level_converged = run_stage(Stage::kTukey, 6, false);
        if (translation_first) predicted = PredictedError(s, final_H, final_sigma2, 6);
        if (translation_first && (!level_converged || iterations >= options.max_iterations ||
                                  !(*predicted <= options.max_predicted_error_px))) {
          tl = huber_tl;
          gain = huber_gain;
          bias = huber_bias;
          block_weight = huber_weights;
          iterations = huber_iterations;  // the budget counts the measurement's own iterations
          level_converged = run_stage(Stage::kTukey, 2, false);
          final_dof = 2;
          predicted.reset();
          result.model = KltModel::kTranslation;
        }
      }
    }
    t = FromLevel(tl, scale);
    if (level == 0) {
      converged_final = level_converged;
      result.predicted_error_px = predicted ? *predicted : PredictedError(s, final_H, final_sigma2, final_dof);
    }
  }

  result.T = t;
  result.iterations = iterations;
  result.converged = converged_final;
  result.inlier_share = options.robust ? inlier_share : 1.0;
  result.changed_share = changed_share;
  const GradErrorSums ge = GradErrorOver(fi, fj, t, options.robust ? &block_weight : nullptr, final_block_size,
                                         final_blocks_x);
  result.e_grad = ge.den > 0 ? ge.num / ge.den : 1.0;
  const int stride = GradErrorStride(fj.width(), fj.height());
  result.overlap_share = ge.pixels / std::max(1.0, std::ceil(double(fj.width()) / stride) *
                                                       std::ceil(double(fj.height()) / stride));

  result.failure = Verdict(result, options);
  result.success = result.failure.empty();
  result.aligned = result.success || AlignmentFailure(result, options).empty();
  return result;
}

}  // namespace combwatch
