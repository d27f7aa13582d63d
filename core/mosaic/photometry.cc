#include "core/mosaic/photometry.h"

#include <algorithm>
#include <array>
#include <atomic>
#include <functional>
#include <cmath>
#include <numeric>
#include <string>
#include <thread>
#include <unordered_map>

#include <Eigen/Sparse>
#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

// Thumbnail grey levels are stored as 16-bit, 8-bit level * kLevelScale, so
// the area average keeps its fraction; 0 marks a pixel not to sample.
constexpr double kLevelScale = 128.0;
// Raw levels outside [kDark, kBright] say nothing about gain (clipped).
constexpr double kDark = 4, kBright = 251;
// A shrunk heatmap above this (of 255) means a bee reaches the thumbnail pixel.
constexpr int kBeeHeat = 25;
// Pairs are chosen per direction for about this share of overlap, at least kMinOverlap.
constexpr double kTargetOverlap = 0.5, kMinOverlap = 0.1;
constexpr int kMinSamplesPerPair = 8;
constexpr int kSectors = 8;
// V must stay at least this anywhere on the frame.
constexpr double kMinVignetting = 0.3;
// An estimate that leaves the overlaps' residual above this share of the raw
// one is dropped for the identity model.
constexpr double kMaxKeptResidual = 0.9;

struct Thumbs {
  int factor = 1, width = 0, height = 0;
  double fx = 1, fy = 1;  // frame px per thumbnail px
  std::vector<cv::Mat> images;  // CV_16UC1 per frame; empty when not loaded
};

struct Sample {
  uint32_t i, j;
  float value_i, value_j;  // raw 8-bit levels
  float r2_i, r2_j;        // squared normalised radius
};

void ParallelFor(size_t n, int threads, const std::function<void(size_t)>& body) {
  const size_t t = size_t(std::max(1, threads));
  if (t == 1 || n < 2) {
    for (size_t i = 0; i < n; ++i) body(i);
    return;
  }
  std::atomic<size_t> next{0};
  std::vector<std::thread> pool;
  for (size_t w = 0; w < std::min(t, n); ++w)
    pool.emplace_back([&] {
      for (size_t i; (i = next.fetch_add(1)) < n;) body(i);
    });
  for (auto& th : pool) th.join();
}

Thumbs LoadThumbs(const Scan& scan, const std::vector<std::optional<Affine2>>& poses, const PhotometryOptions& o,
                  std::vector<ScanIssue>* issues) {
  Thumbs t;
  const int w = scan.meta.width, h = scan.meta.height;
  t.factor = std::max(1, int(std::lround(double(w) / o.thumbnail_width)));
  t.width = std::max(2, w / t.factor);
  t.height = std::max(2, h / t.factor);
  t.fx = double(w) / t.width;
  t.fy = double(h) / t.height;
  t.images.resize(scan.frames.size());
  std::vector<std::string> errors(scan.frames.size());
  ParallelFor(scan.frames.size(), o.threads, [&](size_t k) {
    if (k >= poses.size() || !poses[k]) return;
    auto raw = LoadFrameImage(scan, k);
    if (!raw.ok()) {
      errors[k] = raw.error().message;
      return;
    }
    // Area averages at 16 bits in thumbnail units (one fast pass at full
    // resolution each), and the share of unclipped pixels behind each.
    const bool sixteen = raw->depth() == CV_16U;
    cv::Mat scaled, valid, thumb, small_valid;
    raw->convertTo(scaled, CV_16U, sixteen ? kLevelScale / 257.0 : kLevelScale);
    cv::inRange(*raw, cv::Scalar(sixteen ? kDark * 257 : kDark), cv::Scalar(sixteen ? kBright * 257 : kBright), valid);
    cv::resize(scaled, thumb, cv::Size(t.width, t.height), 0, 0, cv::INTER_AREA);
    cv::resize(valid, small_valid, cv::Size(t.width, t.height), 0, 0, cv::INTER_AREA);
    thumb.setTo(0, small_valid < 250);  // a clipped pixel inside
    if (scan.has_heatmaps) {
      auto heat = LoadHeatmap(scan, k);
      if (heat.ok()) {
        cv::Mat small_heat;
        cv::resize(*heat, small_heat, cv::Size(t.width, t.height), 0, 0, cv::INTER_AREA);
        thumb.setTo(0, small_heat > kBeeHeat);
      }
    }
    t.images[k] = thumb;
  });
  if (issues)
    for (size_t k = 0; k < errors.size(); ++k)
      if (!errors[k].empty())
        issues->push_back({"frames/" + scan.frames[k].file, 0, errors[k] + "; left out of the photometry"});
  return t;
}

// Bilinear sample of a thumbnail at (p, q); false where any neighbour is unsampled.
bool SampleThumb(const cv::Mat& thumb, double p, double q, float* value) {
  if (p < 0 || q < 0 || p > thumb.cols - 1.001 || q > thumb.rows - 1.001) return false;
  const int p0 = int(p), q0 = int(q);
  const double ap = p - p0, aq = q - q0;
  const uint16_t* r0 = thumb.ptr<uint16_t>(q0);
  const uint16_t* r1 = thumb.ptr<uint16_t>(q0 + 1);
  const uint16_t a = r0[p0], b = r0[p0 + 1], c = r1[p0], d = r1[p0 + 1];
  if (a == 0 || b == 0 || c == 0 || d == 0) return false;
  *value = float(((1 - ap) * ((1 - aq) * a + aq * c) + ap * ((1 - aq) * b + aq * d)) / kLevelScale);
  return true;
}

// Up to kSectors partners per frame: in each direction the overlapping frame
// whose overlap is closest to kTargetOverlap. Pairs (i < j), each once.
std::vector<std::pair<uint32_t, uint32_t>> ChoosePairs(const std::vector<std::optional<Affine2>>& poses,
                                                       const Thumbs& thumbs, int w, int h) {
  struct Centre {
    double x, y;
  };
  const size_t n = thumbs.images.size();
  std::vector<std::optional<Centre>> centre(n);
  const double cu = 0.5 * (w - 1), cv = 0.5 * (h - 1);
  double min_x = 1e300, min_y = 1e300;
  for (size_t k = 0; k < n; ++k) {
    if (thumbs.images[k].empty()) continue;
    Centre c;
    poses[k]->Apply(cu, cv, &c.x, &c.y);
    centre[k] = c;
    min_x = std::min(min_x, c.x), min_y = std::min(min_y, c.y);
  }
  // Grid of w x h cells: overlapping frames lie in the 3 x 3 cells around.
  std::unordered_map<int64_t, std::vector<uint32_t>> grid;
  auto cell = [&](const Centre& c) {
    return std::array<int64_t, 2>{int64_t(std::floor((c.x - min_x) / w)), int64_t(std::floor((c.y - min_y) / h))};
  };
  auto key = [](int64_t gx, int64_t gy) { return gx * 1'000'003 + gy; };
  for (size_t k = 0; k < n; ++k)
    if (centre[k]) {
      const auto g = cell(*centre[k]);
      grid[key(g[0], g[1])].push_back(uint32_t(k));
    }
  std::vector<std::pair<uint32_t, uint32_t>> pairs;
  for (size_t i = 0; i < n; ++i) {
    if (!centre[i]) continue;
    std::array<double, kSectors> best_score;
    std::array<int64_t, kSectors> best;
    best_score.fill(1e300);
    best.fill(-1);
    const auto g = cell(*centre[i]);
    for (int64_t dy = -1; dy <= 1; ++dy)
      for (int64_t dx = -1; dx <= 1; ++dx) {
        const auto it = grid.find(key(g[0] + dx, g[1] + dy));
        if (it == grid.end()) continue;
        for (const uint32_t j : it->second) {
          if (j == i) continue;
          const double ox = centre[j]->x - centre[i]->x, oy = centre[j]->y - centre[i]->y;
          const double overlap = std::max(0.0, 1 - std::abs(ox) / w) * std::max(0.0, 1 - std::abs(oy) / h);
          if (overlap < kMinOverlap) continue;
          const double angle = std::atan2(oy, ox);
          const int s = std::clamp(int(std::floor((angle + M_PI) / (2 * M_PI) * kSectors)), 0, kSectors - 1);
          const double score = std::abs(overlap - kTargetOverlap);
          if (score < best_score[s]) best_score[s] = score, best[s] = j;
        }
      }
    for (const int64_t j : best)
      if (j >= 0) pairs.emplace_back(uint32_t(std::min<size_t>(i, j)), uint32_t(std::max<size_t>(i, j)));
  }
  std::sort(pairs.begin(), pairs.end());
  pairs.erase(std::unique(pairs.begin(), pairs.end()), pairs.end());
  return pairs;
}

std::vector<Sample> PairSamples(uint32_t i, uint32_t j, const std::vector<std::optional<Affine2>>& poses,
                                const Thumbs& t, int w, int h, int wanted) {
  const Affine2 m = poses[j]->Inverse() * *poses[i];  // frame i px -> frame j px
  const double cu = 0.5 * (w - 1), cv = 0.5 * (h - 1), inv_r2 = 1.0 / (cu * cu + cv * cv);
  // Overlap share from the centre offset, for the stride.
  double jx, jy;
  m.Apply(cu, cv, &jx, &jy);
  const double overlap = std::max(0.05, (1 - std::abs(jx - cu) / w) * (1 - std::abs(jy - cv) / h));
  const int stride = std::max(1, int(std::sqrt(overlap * t.width * t.height / std::max(1, wanted))));
  std::vector<Sample> out;
  const cv::Mat& ti = t.images[i];
  const cv::Mat& tj = t.images[j];
  for (int q = stride / 2; q < t.height; q += stride) {
    const uint16_t* row = ti.ptr<uint16_t>(q);
    for (int p = stride / 2; p < t.width; p += stride) {
      if (row[p] == 0) continue;
      const double u = (p + 0.5) * t.fx - 0.5, v = (q + 0.5) * t.fy - 0.5;
      double u2, v2;
      m.Apply(u, v, &u2, &v2);
      float value_j;
      if (!SampleThumb(tj, (u2 + 0.5) / t.fx - 0.5, (v2 + 0.5) / t.fy - 0.5, &value_j)) continue;
      const double ri = ((u - cu) * (u - cu) + (v - cv) * (v - cv)) * inv_r2;
      const double rj = ((u2 - cu) * (u2 - cu) + (v2 - cv) * (v2 - cv)) * inv_r2;
      out.push_back({i, j, float(row[p] / kLevelScale), value_j, float(ri), float(rj)});
    }
  }
  return out;
}

double VignettingAt(double k1, double k2, double r2) { return 1 + k1 * r2 + k2 * r2 * r2; }

bool VignettingValid(double k1, double k2) {
  for (int s = 0; s <= 10; ++s)
    if (VignettingAt(k1, k2, 0.1 * s) < kMinVignetting) return false;
  return true;
}

}  // namespace

bool PhotometryOptions::IsValid(std::string* error) const {
  if (thumbnail_width < 8) return *error = "photometry thumbnail_width must be at least 8", false;
  if (samples_per_pair < kMinSamplesPerPair)
    return *error = "photometry samples_per_pair must be at least " + std::to_string(kMinSamplesPerPair), false;
  if (iterations < 1 || iterations > 100) return *error = "photometry iterations must be in 1..100", false;
  if (!(prior_weight > 0)) return *error = "photometry prior_weight must be positive", false;
  if (threads < 1) return *error = "photometry threads must be at least 1", false;
  return true;
}

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  const size_t m = v.size() / 2;
  std::nth_element(v.begin(), v.begin() + m, v.end());
  return v[m];
}

double RobustRms(const std::vector<double>& e) {
  std::vector<double> a(e.size());
  for (size_t s = 0; s < e.size(); ++s) a[s] = std::abs(e[s]);
  return 1.4826 * Median(std::move(a));
}

double Photometry::Vignetting(double u, double v) const {
  const double cu = 0.5 * (width - 1), cv = 0.5 * (height - 1);
  const double r2 = ((u - cu) * (u - cu) + (v - cv) * (v - cv)) / (cu * cu + cv * cv);
  return VignettingAt(k1, k2, r2);
}

void Photometry::BuildTables() {
  inverse_vignetting.create(height, width, CV_32F);
  for (int v = 0; v < height; ++v) {
    float* row = inverse_vignetting.ptr<float>(v);
    for (int u = 0; u < width; ++u) row[u] = float(1.0 / Vignetting(u, v));
  }
}

cv::Mat Photometry::Correct(size_t k, const cv::Mat& raw) const {
  const Frame f = k < frames.size() ? frames[k] : Frame{};
  // out = a * (I - o) / (g V) + b in one pass: a table of a (I - o) / g over
  // the grey levels, times 1 / V per pixel.
  const double a = f.out_scale * out_gain, b = f.out_scale * out_offset + f.out_shift;
  const bool sixteen = raw.depth() == CV_16U;
  std::vector<float> table(sixteen ? 65536 : 256);
  for (size_t v = 0; v < table.size(); ++v)
    table[v] = float(a * ((sixteen ? v / 257.0 : double(v)) - f.offset) / f.gain);
  const bool vignetting = !inverse_vignetting.empty() && inverse_vignetting.size() == raw.size();
  const float shift = float(b);
  cv::Mat out(raw.size(), CV_8UC1);
  std::vector<float> row_level(size_t(raw.cols));
  for (int v = 0; v < raw.rows; ++v) {
    float* level = row_level.data();
    if (sixteen) {
      const uint16_t* src = raw.ptr<uint16_t>(v);
      for (int u = 0; u < raw.cols; ++u) level[u] = table[src[u]];
    } else {
      const uint8_t* src = raw.ptr<uint8_t>(v);
      for (int u = 0; u < raw.cols; ++u) level[u] = table[src[u]];
    }
    if (vignetting) {
      const float* inv = inverse_vignetting.ptr<float>(v);
#pragma omp simd
      for (int u = 0; u < raw.cols; ++u) level[u] *= inv[u];
    }
    uint8_t* dst = out.ptr<uint8_t>(v);
#pragma omp simd
    for (int u = 0; u < raw.cols; ++u) {
      const float x = level[u] + shift + 0.5f;
      dst[u] = uint8_t(x <= 0.f ? 0.f : x >= 255.f ? 255.f : x);
    }
  }
  return out;
}

Result<Photometry> EstimatePhotometry(const Scan& scan, const std::vector<std::optional<Affine2>>& poses,
                                      const PhotometryOptions& options, std::vector<ScanIssue>* issues) {
  std::string why;
  if (!options.IsValid(&why)) return Error{why};
  if (poses.size() != scan.frames.size())
    return Error{"photometry: " + std::to_string(poses.size()) + " poses for " + std::to_string(scan.frames.size()) +
                 " frames"};
  const int w = scan.meta.width, h = scan.meta.height;
  std::vector<std::optional<Affine2>> usable(poses.size());
  for (size_t k = 0; k < poses.size(); ++k)
    if (poses[k] && std::abs(poses[k]->Determinant()) > 1e-6) usable[k] = poses[k];
  const Thumbs thumbs = LoadThumbs(scan, usable, options, issues);
  const auto pairs = ChoosePairs(usable, thumbs, w, h);
  std::vector<std::vector<Sample>> per_pair(pairs.size());
  ParallelFor(pairs.size(), options.threads, [&](size_t p) {
    per_pair[p] = PairSamples(pairs[p].first, pairs[p].second, usable, thumbs, w, h, options.samples_per_pair);
    if (int(per_pair[p].size()) < kMinSamplesPerPair) per_pair[p].clear();
  });

  Photometry out;
  out.width = w;
  out.height = h;
  const size_t n = scan.frames.size();
  out.frames.resize(n);
  std::vector<double> x(2 * n + 2, 0.0);  // log gain, offset per frame; k1, k2
  size_t total = 0, used_pairs = 0;
  for (const auto& s : per_pair) {
    total += s.size();
    if (!s.empty()) ++used_pairs;
    for (const Sample& e : s) out.frames[e.i].estimated = out.frames[e.j].estimated = true;
  }
  out.pairs = used_pairs;
  out.samples = total;
  if (total == 0) {
    out.BuildTables();
    return out;
  }
  std::vector<double> before;
  before.reserve(total);
  for (const auto& s : per_pair)
    for (const Sample& e : s) before.push_back(e.value_i - e.value_j);
  out.residual_before = RobustRms(before);

  const int nk = options.vignetting ? 2 : 0;
  const size_t dim = 2 * n + nk;
  // The residual of a sample in frame i's raw grey levels: frame i's level
  // less frame j's level carried into frame i (I_j through L into I_i), and
  // its derivatives by li, oi, lj, oj, k1, k2. In raw levels, a common gain
  // or a vignetting that grows at the corners cannot shrink it.
  auto residual = [&](const Sample& e, double* jac) {
    const double gi = std::exp(x[2 * e.i]), oi = x[2 * e.i + 1];
    const double gj = std::exp(x[2 * e.j]), oj = x[2 * e.j + 1];
    const double vi = VignettingAt(x[2 * n], x[2 * n + 1], e.r2_i), vj = VignettingAt(x[2 * n], x[2 * n + 1], e.r2_j);
    const double ratio = gi * vi / (gj * vj), d = e.value_j - oj, carried = ratio * d;
    jac[0] = -carried;
    jac[1] = -1;
    jac[2] = carried;
    jac[3] = ratio;
    jac[4] = -carried * (e.r2_i / vi - e.r2_j / vj);
    jac[5] = -carried * (e.r2_i * e.r2_i / vi - e.r2_j * e.r2_j / vj);
    return e.value_i - carried - oi;
  };
  // Brightness L of frame k's level `value` under the current parameters (the output scale).
  auto level = [&](uint32_t k, float value, float r2) {
    return (value - x[2 * k + 1]) / (std::exp(x[2 * k]) * VignettingAt(x[2 * n], x[2 * n + 1], r2));
  };
  std::vector<double> residuals(total);
  auto evaluate = [&] {
    size_t s = 0;
    double jac[6];
    for (const auto& pair : per_pair)
      for (const Sample& e : pair) residuals[s++] = residual(e, jac);
  };
  const double prior_gain = options.prior_weight * 128.0 * 128.0;  // a unit of log gain ~ 128 levels
  const double prior_offset = options.prior_weight;
  const double prior_k = options.prior_weight * 128.0 * 128.0;
  for (int it = 0; it < options.iterations; ++it) {
    evaluate();
    const double sigma = std::max(0.5, RobustRms(residuals));
    const double cauchy = 2.385 * sigma;  // Cauchy weights: moving bees are gross outliers, not noise
    std::vector<Eigen::Triplet<double>> triplets;
    triplets.reserve(used_pairs * 36 + dim);
    Eigen::VectorXd grad = Eigen::VectorXd::Zero(dim);
    Eigen::Matrix2d hkk = Eigen::Matrix2d::Zero();
    size_t s = 0;
    for (const auto& pair : per_pair) {
      if (pair.empty()) continue;
      Eigen::Matrix<double, 6, 6> local = Eigen::Matrix<double, 6, 6>::Zero();  // li oi lj oj k1 k2
      Eigen::Matrix<double, 6, 1> local_grad = Eigen::Matrix<double, 6, 1>::Zero();
      for (const Sample& e : pair) {
        Eigen::Matrix<double, 6, 1> jac;
        residual(e, jac.data());
        const double r = residuals[s++];
        const double weight = 1.0 / (1.0 + (r / cauchy) * (r / cauchy));
        local.noalias() += weight * jac * jac.transpose();
        local_grad += weight * r * jac;
      }
      const size_t idx[6] = {2 * size_t(pair[0].i), 2 * size_t(pair[0].i) + 1, 2 * size_t(pair[0].j),
                             2 * size_t(pair[0].j) + 1, 2 * n, 2 * n + 1};
      const int m = 4 + nk;
      for (int a = 0; a < m; ++a) {
        grad[idx[a]] += local_grad[a];
        for (int b = 0; b < m; ++b)
          if (a >= 4 && b >= 4)
            hkk(a - 4, b - 4) += local(a, b);
          else
            triplets.emplace_back(int(idx[a]), int(idx[b]), local(a, b));
      }
    }
    for (size_t k = 0; k < n; ++k) {
      triplets.emplace_back(int(2 * k), int(2 * k), prior_gain);
      triplets.emplace_back(int(2 * k + 1), int(2 * k + 1), prior_offset);
      grad[2 * k] += prior_gain * x[2 * k];
      grad[2 * k + 1] += prior_offset * x[2 * k + 1];
    }
    for (int a = 0; a < nk; ++a) {
      for (int b = 0; b < nk; ++b) triplets.emplace_back(int(2 * n + a), int(2 * n + b), hkk(a, b));
      triplets.emplace_back(int(2 * n + a), int(2 * n + a), prior_k);
      grad[2 * n + a] += prior_k * x[2 * n + a];
    }
    Eigen::SparseMatrix<double> hessian(static_cast<int>(dim), static_cast<int>(dim));
    hessian.setFromTriplets(triplets.begin(), triplets.end());
    Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>> solver(hessian);
    if (solver.info() != Eigen::Success) break;
    const Eigen::VectorXd step = solver.solve(-grad);
    if (solver.info() != Eigen::Success || !step.allFinite()) break;
    double shrink = 1.0;
    while (nk > 0 && !VignettingValid(x[2 * n] + shrink * step[2 * n], x[2 * n + 1] + shrink * step[2 * n + 1]) &&
           shrink > 1e-3)
      shrink *= 0.5;
    for (size_t d = 0; d < dim; ++d) x[d] += shrink * step[d];
    if (shrink * step.lpNorm<Eigen::Infinity>() < 1e-6) break;
  }
  evaluate();
  for (size_t k = 0; k < n; ++k) out.frames[k].gain = std::exp(x[2 * k]), out.frames[k].offset = x[2 * k + 1];
  if (nk > 0) out.k1 = x[2 * n], out.k2 = x[2 * n + 1];
  // Output scale: the corrected samples get the raw samples' mean and spread.
  double raw_sum = 0, raw_sq = 0, l_sum = 0, l_sq = 0;
  size_t count = 0;
  for (const auto& pair : per_pair)
    for (const Sample& e : pair)
      for (int side = 0; side < 2; ++side) {
        const uint32_t k = side == 0 ? e.i : e.j;
        const float value = side == 0 ? e.value_i : e.value_j;
        const double l = level(k, value, side == 0 ? e.r2_i : e.r2_j);
        raw_sum += value, raw_sq += double(value) * value, l_sum += l, l_sq += l * l;
        ++count;
      }
  const double raw_mean = raw_sum / count, l_mean = l_sum / count;
  const double raw_sd = std::sqrt(std::max(0.0, raw_sq / count - raw_mean * raw_mean));
  const double l_sd = std::sqrt(std::max(0.0, l_sq / count - l_mean * l_mean));
  out.out_gain = l_sd > 1e-9 ? raw_sd / l_sd : 1.0;
  out.out_offset = raw_mean - out.out_gain * l_mean;
  out.residual_after = RobustRms(residuals);
  if (out.residual_after > kMaxKeptResidual * out.residual_before) {
    // The model explains the overlaps no better than the raw levels (under a
    // bee carpet the overlaps differ by the bees, not by the light): raw
    // levels are the honest choice.
    const size_t pairs = out.pairs, samples = out.samples;
    const double before = out.residual_before, after = out.residual_after;
    std::vector<bool> estimated(n);
    for (size_t k = 0; k < n; ++k) estimated[k] = out.frames[k].estimated;
    out = Photometry{};
    out.width = w, out.height = h;
    out.frames.resize(n);
    for (size_t k = 0; k < n; ++k) out.frames[k].estimated = estimated[k];
    out.pairs = pairs, out.samples = samples, out.residual_before = before, out.residual_after = after;
    out.identity_kept = true;
  }
  out.BuildTables();
  return out;
}

}  // namespace combwatch
