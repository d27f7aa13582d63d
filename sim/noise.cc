#include "sim/noise.h"

#include <algorithm>

#include "sim/random.h"

namespace combwatch::sim::detail {
namespace {

// Circular 1D Gaussian blur of each row (stride 1) or column (stride kSize).
void BlurPeriodic(std::vector<float>* values, double sigma_texels, bool along_rows) {
  const int n = NoiseTable::kSize;
  const int radius = static_cast<int>(std::ceil(3.0 * sigma_texels));
  std::vector<float> kernel(2 * radius + 1);
  double sum = 0;
  for (int i = -radius; i <= radius; ++i) {
    kernel[i + radius] = static_cast<float>(std::exp(-0.5 * i * i / (sigma_texels * sigma_texels)));
    sum += kernel[i + radius];
  }
  for (float& k : kernel) k = static_cast<float>(k / sum);
  std::vector<float> line(n);
  for (int l = 0; l < n; ++l) {
    auto at = [&](int i) -> float& {
      return along_rows ? (*values)[static_cast<size_t>(l) * n + i] : (*values)[static_cast<size_t>(i) * n + l];
    };
    for (int i = 0; i < n; ++i) {
      float s = 0.f;
      for (int k = -radius; k <= radius; ++k) s += kernel[k + radius] * at((i + k + n) & NoiseTable::kMask);
      line[i] = s;
    }
    for (int i = 0; i < n; ++i) at(i) = line[i];
  }
}

}  // namespace

NoiseTable::NoiseTable(uint64_t seed) : values_(static_cast<size_t>(kSize) * kSize) {
  for (size_t i = 0; i < values_.size(); ++i) values_[i] = static_cast<float>(ToGaussian(Hash(seed, kStreamTexture, i)));
  // sigma 1.2 texels: the spectrum falls to 1% at a wavelength of ~2.6 texels.
  BlurPeriodic(&values_, 1.2, true);
  BlurPeriodic(&values_, 1.2, false);
  double mean = 0, sq = 0;
  for (float v : values_) mean += v;
  mean /= static_cast<double>(values_.size());
  for (float v : values_) sq += (v - mean) * (v - mean);
  const double inv_std = 1.0 / std::sqrt(sq / static_cast<double>(values_.size()));
  for (float& v : values_) v = static_cast<float>((v - mean) * inv_std);
}

Fbm::Fbm(const NoiseTable* table, uint64_t key, double base_texel_mm, int max_octaves, double gain,
         double min_texel_mm)
    : table_(table) {
  double texel = base_texel_mm, amp = 1.0, total = 0.0;
  max_octaves = std::min(max_octaves, kMaxOctaves);
  for (int i = 0; i < max_octaves && texel >= min_texel_mm; ++i) {
    const uint64_t h = Hash(key, static_cast<uint64_t>(i));
    const double angle = 6.283185307179586 * ToUnit(Hash(h, 1));
    FbmOctave& o = octaves_[count_++];
    o.scale = 1.0 / texel;
    o.cr = std::cos(angle);
    o.sr = std::sin(angle);
    o.ox = NoiseTable::kSize * ToUnit(Hash(h, 2));
    o.oy = NoiseTable::kSize * ToUnit(Hash(h, 3));
    o.amp = static_cast<float>(amp);
    total += amp * amp;
    texel *= 0.5;
    amp *= gain;
  }
  // Normalise to unit variance as if the octaves were independent.
  if (count_ > 0) {
    const float norm = static_cast<float>(1.0 / std::sqrt(total));
    for (int i = 0; i < count_; ++i) octaves_[i].amp *= norm;
  }
}

Fbm Fbm::Anisotropic(const NoiseTable* table, uint64_t key, double texel_x_mm, double texel_y_mm,
                     double min_texel_mm) {
  Fbm f;
  f.table_ = table;
  texel_x_mm = std::max(texel_x_mm, min_texel_mm);
  texel_y_mm = std::max(texel_y_mm, min_texel_mm);
  FbmOctave& o = f.octaves_[f.count_++];
  o.scale = 1.0 / texel_x_mm;
  o.cr = 1.0;
  o.sr = 0.0;
  o.ox = NoiseTable::kSize * ToUnit(Hash(key, 2));
  o.oy = NoiseTable::kSize * ToUnit(Hash(key, 3));
  o.amp = 1.0f;
  f.aniso_ = texel_x_mm / texel_y_mm;
  return f;
}

}  // namespace combwatch::sim::detail
