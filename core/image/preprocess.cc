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

cv::Mat Smooth(const cv::Mat& in, double sigma) {
  if (sigma <= 0) return in.clone();
  cv::Mat out;
  cv::GaussianBlur(in, out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REPLICATE);
  return out;
}

// Gaussian local mean with a wide sigma, computed at a quarter of the
// resolution (the result is smooth at that scale anyway): about 20x cheaper
// than the full-resolution filter.
void LocalMean(const cv::Mat& in, double sigma, cv::Mat* out) {
  const int f = sigma >= 8 ? 4 : 1;
  if (f == 1) {
    cv::GaussianBlur(in, *out, cv::Size(0, 0), sigma, sigma, cv::BORDER_REFLECT);
    return;
  }
  cv::Mat small, blurred;
  cv::resize(in, small, cv::Size((in.cols + f - 1) / f, (in.rows + f - 1) / f), 0, 0, cv::INTER_AREA);
  cv::GaussianBlur(small, blurred, cv::Size(0, 0), sigma / f, sigma / f, cv::BORDER_REFLECT);
  cv::resize(blurred, *out, in.size(), 0, 0, cv::INTER_LINEAR);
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
    cv::Mat raw;
    if (options.contrast == ContrastMethod::kClahe && options.clahe_clip_limit > 0) {
      cv::Mat equalised;
      auto clahe = cv::createCLAHE(options.clahe_clip_limit, cv::Size(options.clahe_tile_grid, options.clahe_tile_grid));
      clahe->apply(image, equalised);
      equalised.convertTo(raw, CV_32F, to_unit);
    } else if (options.contrast == ContrastMethod::kLocal) {
      cv::Mat f, mean, centred(image.size(), CV_32F), squared(image.size(), CV_32F), var;
      image.convertTo(f, CV_32F, to_unit);
      const double s = options.local_sigma_px;
      LocalMean(f, s, &mean);
      for (int v = 0; v < f.rows; ++v) {
        const float* fr = f.ptr<float>(v);
        const float* mr = mean.ptr<float>(v);
        float* cr = centred.ptr<float>(v);
        float* qr = squared.ptr<float>(v);
        for (int u = 0; u < f.cols; ++u) {
          cr[u] = fr[u] - mr[u];
          qr[u] = cr[u] * cr[u];
        }
      }
      LocalMean(squared, s, &var);
      // About +-3 local standard deviations onto [0, 1], like an equalised
      // image; the floor keeps the sensor noise of a flat region from being
      // stretched to full contrast.
      raw.create(image.size(), CV_32F);
      for (int v = 0; v < f.rows; ++v) {
        const float* cr = centred.ptr<float>(v);
        const float* vr = var.ptr<float>(v);
        float* out = raw.ptr<float>(v);
        for (int u = 0; u < f.cols; ++u) out[u] = cr[u] / (6.0f * std::sqrt(vr[u] + 1e-4f)) + 0.5f;
      }
    } else {
      image.convertTo(raw, CV_32F, to_unit);
    }
    cv::Mat raw_weight = weight;
    for (int l = 0; l < options.levels; ++l) {
      if (l > 0) {
        cv::Mat down;
        cv::pyrDown(raw, down);
        raw = down;
        if (!raw_weight.empty()) {
          cv::Mat wdown;
          cv::pyrDown(raw_weight, wdown);
          raw_weight = wdown;
        }
      }
      PyramidLevel level;
      level.scale = 1.0 / double(1 << l);
      level.image = Smooth(raw, options.smooth_sigma_px);
      // Sobel / 8: the slope per pixel, lightly smoothed across the derivative.
      // The same gradients serve the KLT and, at level 0, E_grad.
      cv::Sobel(level.image, level.gx, CV_32F, 1, 0, 3, 1.0 / 8.0, 0, cv::BORDER_REPLICATE);
      cv::Sobel(level.image, level.gy, CV_32F, 0, 1, 3, 1.0 / 8.0, 0, cv::BORDER_REPLICATE);
      level.weight = raw_weight.empty() ? cv::Mat() : raw_weight.clone();
      out.levels.push_back(std::move(level));
    }
    cv::magnitude(out.levels[0].gx, out.levels[0].gy, out.grad_mag);
  } catch (const cv::Exception& e) {
    return Error{std::string("preprocess: OpenCV: ") + e.what()};
  }
  return out;
}

}  // namespace combwatch
