// Band-limited value noise for textures (internal to sim/).
//
// NoiseTable is a periodic 256x256 field of zero mean and unit variance whose
// spectrum is cut off by a Gaussian (features of ~6 texels), so bilinear
// sampling is a smooth function of the sample point. Fbm sums rotated and
// offset octaves of it in millimetres; octaves finer than the output pixel
// (texel below 0.8 px) are left out, so textures never alias and a rendered
// frame stays a smooth function of the pose.
#pragma once

#include <cmath>
#include <cstdint>
#include <vector>

namespace combwatch::sim::detail {

// floor() without a libm call (the baseline x86-64 ISA has no SSE4.1 round).
inline int64_t FloorToInt(double x) {
  const int64_t i = static_cast<int64_t>(x);
  return i - (static_cast<double>(i) > x ? 1 : 0);
}

class NoiseTable {
 public:
  static constexpr int kBits = 8;
  static constexpr int kSize = 1 << kBits;
  static constexpr int kMask = kSize - 1;

  explicit NoiseTable(uint64_t seed);

  // x, y in texels; periodic.
  float Sample(double x, double y) const {
    const int64_t ix = FloorToInt(x), iy = FloorToInt(y);
    const float tx = static_cast<float>(x - static_cast<double>(ix)), ty = static_cast<float>(y - static_cast<double>(iy));
    const int x0 = static_cast<int>(ix & kMask), x1 = (x0 + 1) & kMask;
    const float* r0 = &values_[static_cast<size_t>(iy & kMask) << kBits];
    const float* r1 = &values_[static_cast<size_t>((iy + 1) & kMask) << kBits];
    const float a = r0[x0] + (r0[x1] - r0[x0]) * tx;
    const float b = r1[x0] + (r1[x1] - r1[x0]) * tx;
    return a + (b - a) * ty;
  }

 private:
  std::vector<float> values_;
};

// Several smooth fields sampled once on a world-fixed grid and interpolated
// bilinearly: exact for every pose (the grid is in world mm, not in image
// pixels) and far cheaper than their octaves per pixel. Outside the grid the
// border values continue.
template <int kChannels>
class FieldGrid {
 public:
  FieldGrid() = default;
  // Covers [x0, x1] x [y0, y1] mm with spacing_mm; f(x, y, out[kChannels]).
  template <typename F>
  FieldGrid(double x0, double y0, double x1, double y1, double spacing_mm, F&& f) : x0_(x0), y0_(y0) {
    inv_spacing_ = 1.0 / spacing_mm;
    nx_ = static_cast<int>(std::ceil((x1 - x0) * inv_spacing_)) + 2;
    ny_ = static_cast<int>(std::ceil((y1 - y0) * inv_spacing_)) + 2;
    values_.resize(static_cast<size_t>(nx_) * ny_ * kChannels);
    for (int j = 0; j < ny_; ++j) {
      for (int i = 0; i < nx_; ++i) {
        f(x0 + i * spacing_mm, y0 + j * spacing_mm, &values_[(static_cast<size_t>(j) * nx_ + i) * kChannels]);
      }
    }
  }
  void Sample(double x, double y, float* out) const {
    double gx = (x - x0_) * inv_spacing_, gy = (y - y0_) * inv_spacing_;
    gx = gx < 0 ? 0 : (gx > nx_ - 1.001 ? nx_ - 1.001 : gx);
    gy = gy < 0 ? 0 : (gy > ny_ - 1.001 ? ny_ - 1.001 : gy);
    const int ix = static_cast<int>(gx), iy = static_cast<int>(gy);
    const float tx = static_cast<float>(gx - ix), ty = static_cast<float>(gy - iy);
    const float* p00 = &values_[(static_cast<size_t>(iy) * nx_ + ix) * kChannels];
    const float* p10 = p00 + kChannels;
    const float* p01 = p00 + static_cast<size_t>(nx_) * kChannels;
    const float* p11 = p01 + kChannels;
    for (int c = 0; c < kChannels; ++c) {
      const float a = p00[c] + (p10[c] - p00[c]) * tx;
      const float b = p01[c] + (p11[c] - p01[c]) * tx;
      out[c] = a + (b - a) * ty;
    }
  }

 private:
  double x0_ = 0, y0_ = 0, inv_spacing_ = 1;
  int nx_ = 0, ny_ = 0;
  std::vector<float> values_;
};

struct FbmOctave {
  double scale;  // texels per mm
  double cr, sr;  // rotation
  double ox, oy;  // offset in texels
  float amp;
};

// Sum of octaves; the result has roughly unit variance.
class Fbm {
 public:
  Fbm() = default;
  // base_texel_mm: texel of the coarsest octave; each further octave halves
  // it, multiplies the amplitude by `gain`, up to max_octaves and not finer
  // than min_texel_mm.
  Fbm(const NoiseTable* table, uint64_t key, double base_texel_mm, int max_octaves, double gain,
      double min_texel_mm);
  // Anisotropic single-octave field (wood grain): texel sizes along x and y.
  static Fbm Anisotropic(const NoiseTable* table, uint64_t key, double texel_x_mm, double texel_y_mm,
                         double min_texel_mm);

  float operator()(double x_mm, double y_mm) const {
    float s = 0.f;
    for (int i = 0; i < count_; ++i) {
      const FbmOctave& o = octaves_[i];
      const double u = (o.cr * x_mm - o.sr * y_mm) * o.scale + o.ox;
      const double v = (o.sr * x_mm + o.cr * y_mm) * o.scale * aniso_ + o.oy;
      s += o.amp * table_->Sample(u, v);
    }
    return s;
  }
  // out[i] = value at (x0 + i dx, y0 + i dy) for i < n; stepping along the run
  // saves the per-point rotation of every octave.
  void Run(double x0, double y0, double dx, double dy, int n, float* out) const {
    for (int i = 0; i < n; ++i) out[i] = 0.f;
    for (int k = 0; k < count_; ++k) {
      const FbmOctave& o = octaves_[k];
      double u = (o.cr * x0 - o.sr * y0) * o.scale + o.ox;
      double v = (o.sr * x0 + o.cr * y0) * o.scale * aniso_ + o.oy;
      const double du = (o.cr * dx - o.sr * dy) * o.scale, dv = (o.sr * dx + o.cr * dy) * o.scale * aniso_;
      const float amp = o.amp;
      for (int i = 0; i < n; ++i) {
        out[i] += amp * table_->Sample(u + i * du, v + i * dv);
      }
    }
  }
  bool empty() const { return count_ == 0; }

 private:
  static constexpr int kMaxOctaves = 6;
  const NoiseTable* table_ = nullptr;
  FbmOctave octaves_[kMaxOctaves] = {};
  int count_ = 0;
  double aniso_ = 1.0;
};

}  // namespace combwatch::sim::detail
