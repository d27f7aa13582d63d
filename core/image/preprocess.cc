#include "core/image/preprocess.h"

#include <cmath>

#include <opencv2/imgproc.hpp>

namespace combwatch {

bool PreprocessOptions::IsValid(std::string* error) const {
  if (!(local_sigma_px >= 2 && local_sigma_px <= 500)) { *error = "local_sigma_px must be in 2..500"; return false; }
  if (clahe_clip_limit < 0) { *error = "clahe_clip_limit must be >= 0"; return false; }
  if (clahe_tile_grid < 1 || clahe_tile_grid > 64) { *error = "clahe_tile_grid must be in 1..64"; return false; }
  if (smooth_sigma_px < 0 || smooth_sigma_px > 10) { *error = "smooth_sigma_px must be in 0..10"; return false; }
  if (levels < 1 || levels > 8) { *error = "levels must be in 1..8"; return false; }
  return true;
}

size_t PreparedFrame::bytes() const {
  auto b = [](const cv::Mat& m) { return m.empty() ? size_t{0} : m.total() * m.elemSize(); };
  size_t total = b(grad_mag);
  for (const auto& l : levels) total += b(l.image) + b(l.gx) + b(l.gy) + b(l.weight);
  return total;
}

namespace {

// The passes below are fused row by row: a 1920x1080 float plane is 8 MB, and
// this machine streams about 33 GB/s read + write (bench/prepare_bench), so
// every separate pass over a frame costs about half a millisecond before any
// arithmetic. Working rows sit
// in small per-thread buffers (reused, so a new frame pays no page faults for
// its scratch) and only the planes a PreparedFrame keeps are allocated.

struct Scratch {
  std::vector<float> padded;            // a source row with its border replicated (smoothing)
  std::vector<float> sobel_sum, sobel_diff;  // [1 2 1] and [-1 0 1] down the column (gradients)
  std::vector<float> pixels, upsampled;      // a source row as float, a low-resolution plane's row (contrast)
  std::vector<float> ring;              // (2r + 1) horizontally smoothed rows
  cv::Mat plane, plane2;                // image-sized float scratch (contrast, pyramid)
};

Scratch& ThreadScratch() {
  thread_local Scratch s;
  return s;
}

// OpenCV's rule for the Gaussian size of a float image (GaussianBlur with
// Size(0, 0)): radius round(4 sigma).
std::vector<float> GaussianTaps(double sigma) {
  if (sigma <= 0) return {1.f};
  const int size = cvRound(sigma * 4 * 2 + 1) | 1;
  cv::Mat k = cv::getGaussianKernel(size, sigma, CV_32F);
  return std::vector<float>(k.ptr<float>(), k.ptr<float>() + size);
}

// The row kernels below carry most of the arithmetic. They are built for the
// distribution's baseline and for AVX2, chosen at load time (GCC's
// target_clones): the binary still runs on any x86-64 robot PC, and one with
// AVX2 gets twice the lanes. No FMA: the clones give the same sums.
#if defined(__x86_64__) && defined(__GNUC__) && !defined(__clang__) && !defined(__SANITIZE_ADDRESS__)
#define COMBWATCH_ROW_KERNEL __attribute__((target_clones("avx2", "default")))
#else
#define COMBWATCH_ROW_KERNEL
#endif

// out[u] = sum_t k[t] in[u + t] for the 9 taps of sigma 1: unrolled, the loop
// over u vectorised.
COMBWATCH_ROW_KERNEL
void ConvolveRow9(const float* __restrict in, const float* __restrict k, int w, float* __restrict out) {
  const float k0 = k[0], k1 = k[1], k2 = k[2], k3 = k[3], k4 = k[4], k5 = k[5], k6 = k[6], k7 = k[7], k8 = k[8];
  for (int u = 0; u < w; ++u) {
    const float* p = in + u;
    out[u] = k0 * p[0] + k1 * p[1] + k2 * p[2] + k3 * p[3] + k4 * p[4] + k5 * p[5] + k6 * p[6] + k7 * p[7] +
             k8 * p[8];
  }
}

// out[u] = sum_t k[t] rows[t][u] for 9 rows.
COMBWATCH_ROW_KERNEL
void ConvolveColumns9(const float* const* rows, const float* __restrict k, int w, float* __restrict out) {
  const float *__restrict r0 = rows[0], *__restrict r1 = rows[1], *__restrict r2 = rows[2], *__restrict r3 = rows[3],
              *__restrict r4 = rows[4], *__restrict r5 = rows[5], *__restrict r6 = rows[6], *__restrict r7 = rows[7],
              *__restrict r8 = rows[8];
  const float k0 = k[0], k1 = k[1], k2 = k[2], k3 = k[3], k4 = k[4], k5 = k[5], k6 = k[6], k7 = k[7], k8 = k[8];
  for (int u = 0; u < w; ++u)
    out[u] = k0 * r0[u] + k1 * r1[u] + k2 * r2[u] + k3 * r3[u] + k4 * r4[u] + k5 * r5[u] + k6 * r6[u] + k7 * r7[u] +
             k8 * r8[u];
}

// Sobel / 8 of row v from the smoothed rows above, at and below it, and the
// magnitude when `mag` is set. sum and diff have one padding float each side.
COMBWATCH_ROW_KERNEL
void GradientRow(const float* __restrict up, const float* __restrict mid, const float* __restrict down, int w,
                 float* __restrict sum, float* __restrict diff, float* __restrict ox, float* __restrict oy,
                 float* __restrict mag) {
  for (int u = 0; u < w; ++u) {
    sum[u + 1] = up[u] + 2.f * mid[u] + down[u];
    diff[u + 1] = down[u] - up[u];
  }
  sum[0] = sum[1];
  sum[w + 1] = sum[w];
  diff[0] = diff[1];
  diff[w + 1] = diff[w];
  for (int u = 0; u < w; ++u) {
    ox[u] = (sum[u + 2] - sum[u]) * 0.125f;
    oy[u] = (diff[u] + 2.f * diff[u + 1] + diff[u + 2]) * 0.125f;
  }
  if (mag)
    for (int u = 0; u < w; ++u) mag[u] = std::sqrt(ox[u] * ox[u] + oy[u] * oy[u]);
}

// Smoothing with a separable Gaussian (BORDER_REPLICATE), then 3x3 Sobel / 8
// of the smoothed image (BORDER_REPLICATE) and, when asked, the gradient
// magnitude: one pass over `raw`, the outputs written once.
void SmoothAndGradients(const cv::Mat& raw, double sigma, cv::Mat* image, cv::Mat* gx, cv::Mat* gy, cv::Mat* mag) {
  const int w = raw.cols, h = raw.rows;
  const std::vector<float> k = GaussianTaps(sigma);
  const int r = int(k.size() / 2), taps = int(k.size());
  image->create(h, w, CV_32F);
  gx->create(h, w, CV_32F);
  gy->create(h, w, CV_32F);
  if (mag) mag->create(h, w, CV_32F);
  Scratch& s = ThreadScratch();
  s.padded.resize(size_t(w + 2 * r));
  s.sobel_sum.resize(size_t(w + 2));
  s.sobel_diff.resize(size_t(w + 2));
  s.ring.resize(size_t(taps) * size_t(w));
  // Horizontally smoothed source row y, kept in ring slot y % taps.
  int next_h = 0;
  std::vector<const float*> rows;
  auto horizontal = [&](int y) {
    const float* in = raw.ptr<float>(y);
    float* pad = s.padded.data();
    for (int t = 0; t < r; ++t) {
      pad[t] = in[0];
      pad[r + w + t] = in[w - 1];
    }
    std::copy(in, in + w, pad + r);
    float* out = s.ring.data() + size_t(y % taps) * size_t(w);
    if (taps == 9) {
      ConvolveRow9(pad, k.data(), w, out);
    } else {
      for (int u = 0; u < w; ++u) out[u] = 0.f;
      for (int t = 0; t < taps; ++t) {
        const float kt = k[size_t(t)];
        const float* p = pad + t;
        for (int u = 0; u < w; ++u) out[u] += kt * p[u];
      }
    }
  };
  auto smooth_row = [&](int v) {
    const int last = std::min(v + r, h - 1);
    while (next_h <= last) horizontal(next_h++);
    float* out = image->ptr<float>(v);
    rows.resize(size_t(taps));
    for (int t = 0; t < taps; ++t)
      rows[size_t(t)] = s.ring.data() + size_t(std::clamp(v + t - r, 0, h - 1) % taps) * size_t(w);
    if (taps == 9) {
      ConvolveColumns9(rows.data(), k.data(), w, out);
    } else {
      for (int u = 0; u < w; ++u) out[u] = 0.f;
      for (int t = 0; t < taps; ++t) {
        const float kt = k[size_t(t)];
        const float* in = rows[size_t(t)];
        for (int u = 0; u < w; ++u) out[u] += kt * in[u];
      }
    }
  };
  // Sobel of row v from smoothed rows v - 1, v, v + 1 (clamped).
  auto gradient_row = [&](int v) {
    GradientRow(image->ptr<float>(std::max(v - 1, 0)), image->ptr<float>(v), image->ptr<float>(std::min(v + 1, h - 1)),
                w, s.sobel_sum.data(), s.sobel_diff.data(), gx->ptr<float>(v), gy->ptr<float>(v), mag ? mag->ptr<float>(v) : nullptr);
  };
  for (int v = 0; v < h; ++v) {
    smooth_row(v);
    if (v > 0) gradient_row(v - 1);
  }
  gradient_row(h - 1);
}

// Bilinear upsampling of a small plane to w x h with OpenCV's INTER_LINEAR
// geometry (pixel centres, src = (dst + 0.5) * small / full - 0.5, clamped),
// one row at a time.
class Upsampler {
 public:
  Upsampler(const cv::Mat& small, int w, int h) : small_(small), h_(h) {
    x0_.resize(size_t(w));
    ax_.resize(size_t(w));
    const double scale = double(small.cols) / w;
    for (int u = 0; u < w; ++u) Coordinate(u, scale, small.cols, &x0_[size_t(u)], &ax_[size_t(u)]);
    column_.resize(size_t(small.cols) + 1);
  }
  void Row(int v, float* out) {
    int y0;
    float ay;
    Coordinate(v, double(small_.rows) / h_, small_.rows, &y0, &ay);
    const float* r0 = small_.ptr<float>(y0);
    const float* r1 = small_.ptr<float>(std::min(y0 + 1, small_.rows - 1));
    const int sw = small_.cols;
    for (int x = 0; x < sw; ++x) column_[size_t(x)] = r0[x] + ay * (r1[x] - r0[x]);
    column_[size_t(sw)] = column_[size_t(sw - 1)];
    const float* c = column_.data();
    if (int(x0_.size()) == 4 * sw) {
      // Exactly 4x: output 4x + t sits at x + (2t - 3) / 8, so fixed weights
      // between neighbours (padded by replication, which is the clamp).
      padded_.resize(size_t(sw) + 2);
      float* p = padded_.data() + 1;
      std::copy(c, c + sw, p);
      p[-1] = c[0];
      p[sw] = c[sw - 1];
      for (int x = 0; x < sw; ++x) {
        const float l = p[x - 1], m = p[x], r = p[x + 1];
        out[4 * x] = 0.375f * l + 0.625f * m;
        out[4 * x + 1] = 0.125f * l + 0.875f * m;
        out[4 * x + 2] = 0.875f * m + 0.125f * r;
        out[4 * x + 3] = 0.625f * m + 0.375f * r;
      }
      return;
    }
    for (size_t u = 0; u < x0_.size(); ++u) {
      const int x = x0_[u];
      out[u] = c[x] + ax_[u] * (c[x + 1] - c[x]);
    }
  }

 private:
  static void Coordinate(int d, double scale, int size, int* i0, float* a) {
    double f = (d + 0.5) * scale - 0.5;
    int i = int(std::floor(f));
    double frac = f - i;
    if (i < 0) {
      i = 0;
      frac = 0;
    }
    if (i >= size - 1) {
      i = size - 1;
      frac = 0;
    }
    *i0 = i;
    *a = float(frac);
  }
  const cv::Mat& small_;
  const int h_;
  std::vector<int> x0_;
  std::vector<float> ax_;
  std::vector<float> column_, padded_;
};

// Mean of each f x f block (partial blocks at the right and bottom average
// the pixels they have): for f dividing the size, what INTER_AREA gives.
class BlockMeans {
 public:
  BlockMeans(int w, int h, int f) : w_(w), f_(f), sums_((h + f - 1) / f, (w + f - 1) / f, CV_32F, cv::Scalar(0)) {
    counts_ = cv::Mat(sums_.size(), CV_32F, cv::Scalar(0));
    for (int y = 0; y < sums_.rows; ++y)
      for (int x = 0; x < sums_.cols; ++x)
        counts_.at<float>(y, x) = float(std::min(f, w - x * f) * std::min(f, h - y * f));
  }
  void Add(int v, const float* row) {
    float* s = sums_.ptr<float>(v / f_);
    const int whole = w_ / f_;
    if (f_ == 4) {
      for (int x = 0; x < whole; ++x) s[x] += (row[4 * x] + row[4 * x + 1]) + (row[4 * x + 2] + row[4 * x + 3]);
    } else {
      for (int x = 0; x < whole; ++x)
        for (int t = 0; t < f_; ++t) s[x] += row[x * f_ + t];
    }
    for (int u = whole * f_; u < w_; ++u) s[whole] += row[u];
  }
  cv::Mat Means() const { return sums_ / counts_; }

 private:
  int w_, f_;
  cv::Mat sums_, counts_;
};

// Gaussian local mean of a smooth quantity: wide sigmas are taken at a
// quarter of the resolution (the result is smooth at that scale anyway).
cv::Mat BlurredSmall(const cv::Mat& means, double sigma) {
  cv::Mat out;
  cv::GaussianBlur(means, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
  return out;
}

// Local contrast normalisation (PreprocessOptions::kLocal) of an 8- or 16-bit
// image into `raw` (CV_32F): c = f - G*f, out = c / (6 sqrt(G*c^2 + 1e-4)) +
// 0.5, that is about +-3 local standard deviations onto [0, 1], like an
// equalised image; the floor keeps the sensor noise of a flat region from
// being stretched to full contrast. For sigma >= 8 the Gaussians run on 4x4
// block means and are upsampled bilinearly, and so is the scale
// 1 / (6 sqrt(...)): three row passes, block sums of f, then c (kept) and the
// block sums of c^2, then the normalisation in place.
void LocalContrast(const cv::Mat& image, double to_unit, double sigma, cv::Mat* raw) {
  const int w = image.cols, h = image.rows;
  const int f = sigma >= 8 ? 4 : 1;
  raw->create(h, w, CV_32F);
  Scratch& s = ThreadScratch();
  s.pixels.resize(size_t(w));
  s.upsampled.resize(size_t(w));
  float* row = s.pixels.data();
  float* upsampled = s.upsampled.data();  // also holds c^2 before its block sums
  const float unit = float(to_unit);
  auto load = [&](int v) {
    if (image.depth() == CV_8U) {
      const uint8_t* in = image.ptr<uint8_t>(v);
      for (int u = 0; u < w; ++u) row[u] = float(in[u]) * unit;
    } else {
      const uint16_t* in = image.ptr<uint16_t>(v);
      for (int u = 0; u < w; ++u) row[u] = float(in[u]) * unit;
    }
  };
  if (f == 1) {
    // Narrow sigma: full-resolution filters.
    cv::Mat full;
    image.convertTo(full, CV_32F, to_unit);
    cv::Mat m, var;
    cv::GaussianBlur(full, m, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
    cv::Mat c = full - m;
    cv::GaussianBlur(c.mul(c), var, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
    for (int v = 0; v < h; ++v) {
      const float* cr = c.ptr<float>(v);
      const float* vr = var.ptr<float>(v);
      float* out = raw->ptr<float>(v);
      for (int u = 0; u < w; ++u) out[u] = cr[u] / (6.0f * std::sqrt(vr[u] + 1e-4f)) + 0.5f;
    }
    return;
  }
  BlockMeans first(w, h, f);
  for (int v = 0; v < h; ++v) {
    load(v);
    first.Add(v, row);
  }
  const cv::Mat mean_blurred = BlurredSmall(first.Means(), sigma / f);
  Upsampler mean_up(mean_blurred, w, h);
  BlockMeans second(w, h, f);
  for (int v = 0; v < h; ++v) {
    load(v);
    mean_up.Row(v, upsampled);
    float* c = raw->ptr<float>(v);
    for (int u = 0; u < w; ++u) {
      c[u] = row[u] - upsampled[u];
      upsampled[u] = c[u] * c[u];
    }
    second.Add(v, upsampled);
  }
  // The scale 1 / (6 sqrt(var + 1e-4)) is taken on the small plane and
  // interpolated: no square root or division per full-resolution pixel.
  cv::Mat scale_small = BlurredSmall(second.Means(), sigma / f);
  for (int y = 0; y < scale_small.rows; ++y) {
    float* p = scale_small.ptr<float>(y);
    for (int x = 0; x < scale_small.cols; ++x) p[x] = 1.0f / (6.0f * std::sqrt(p[x] + 1e-4f));
  }
  Upsampler scale_up(scale_small, w, h);
  for (int v = 0; v < h; ++v) {
    scale_up.Row(v, upsampled);
    float* c = raw->ptr<float>(v);
    for (int u = 0; u < w; ++u) c[u] = c[u] * upsampled[u] + 0.5f;
  }
}

}  // namespace

Result<PreparedFrame> PrepareFrame(const cv::Mat& image, const cv::Mat& weight, const PreprocessOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"preprocess options: " + why};
  if (image.empty() || image.channels() != 1 || (image.depth() != CV_8U && image.depth() != CV_16U)) {
    return Error{"preprocess: image must be a non-empty 8- or 16-bit single-channel image"};
  }
  if (!weight.empty() && (weight.type() != CV_32FC1 || weight.size() != image.size())) {
    return Error{"preprocess: weight must be CV_32FC1 of the image size"};
  }
  const int min_side = 8 << (options.levels - 1);
  if (image.cols < min_side || image.rows < min_side) {
    return Error{"preprocess: image " + std::to_string(image.cols) + "x" + std::to_string(image.rows) +
                 " too small for " + std::to_string(options.levels) + " pyramid levels"};
  }
  PreparedFrame out;
  try {
    const double to_unit = image.depth() == CV_8U ? 1.0 / 255.0 : 1.0 / 65535.0;
    Scratch& scratch = ThreadScratch();
    cv::Mat& raw = scratch.plane;
    if (options.contrast == ContrastMethod::kClahe && options.clahe_clip_limit > 0) {
      cv::Mat equalised;
      auto clahe = cv::createCLAHE(options.clahe_clip_limit, cv::Size(options.clahe_tile_grid, options.clahe_tile_grid));
      clahe->apply(image, equalised);
      equalised.convertTo(raw, CV_32F, to_unit);
    } else if (options.contrast == ContrastMethod::kLocal) {
      LocalContrast(image, to_unit, options.local_sigma_px, &raw);
    } else {
      image.convertTo(raw, CV_32F, to_unit);
    }
    cv::Mat raw_weight = weight;
    cv::Mat* level_raw = &raw;
    for (int l = 0; l < options.levels; ++l) {
      if (l > 0) {
        // Alternate the two scratch planes: pyrDown cannot work in place.
        cv::Mat* down = level_raw == &scratch.plane ? &scratch.plane2 : &scratch.plane;
        cv::pyrDown(*level_raw, *down);
        level_raw = down;
        if (!raw_weight.empty()) {
          cv::Mat wdown;
          cv::pyrDown(raw_weight, wdown);
          raw_weight = wdown;
        }
      }
      PyramidLevel level;
      level.scale = 1.0 / double(1 << l);
      // Sobel / 8: the slope per pixel, lightly smoothed across the derivative.
      // The same gradients serve the KLT and, at level 0, E_grad.
      SmoothAndGradients(*level_raw, options.smooth_sigma_px, &level.image, &level.gx, &level.gy,
                         l == 0 ? &out.grad_mag : nullptr);
      level.weight = raw_weight.empty() ? cv::Mat() : raw_weight.clone();
      out.levels.push_back(std::move(level));
    }
  } catch (const cv::Exception& e) {
    return Error{std::string("preprocess: OpenCV: ") + e.what()};
  }
  return out;
}

}  // namespace combwatch
