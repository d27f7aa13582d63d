// SimScan: renders frame k from world coordinates through its true pose.
//
// Pipeline per frame: comb albedo for every pixel of a canvas a blur radius
// larger than the frame (so frame edges are exact), bees near the frame
// composited bottom layer first (heatmap accumulated alongside), optics blur,
// then lighting (per-row gain, offset and gradient direction, vignetting,
// per-frame flicker) and sensor noise seeded by the frame index, quantised to
// 8 or 16 bits. Nothing but the frame's own buffers is allocated.
#include <algorithm>
#include <cmath>
#include <numbers>

#include <opencv2/imgproc.hpp>

#include "sim/bees.h"
#include "sim/comb.h"
#include "sim/gantry.h"
#include "sim/noise.h"
#include "sim/random.h"
#include "sim/sim.h"

namespace combwatch::sim {
namespace {

// Albedo 1 maps to this share of full scale before lighting.
constexpr float kExposure = 0.85f;

// Per-thread frame buffers, reused: fresh multi-megabyte allocations cost a
// page fault per 4 KiB on every frame.
// work_a and work_b hold the bee layers, then the blur passes.
struct Scratch {
  std::vector<float> canvas, heat, work_a, work_b;
};
Scratch& ThreadScratch() {
  thread_local Scratch scratch;
  return scratch;
}

detail::RectMm CombRect(const SimOptions& o, const detail::GantryModel& gantry) {
  const double px_mm = o.gantry.pixel_size_um / 1000.0;
  const double m = o.comb.margin_mm;
  detail::RectMm r;
  r.x0 = -m;
  r.y0 = -m;
  r.x1 = (o.gantry.cols - 1) * gantry.step_x_mm() + (o.gantry.width - 1) * px_mm + m;
  r.y1 = (o.gantry.rows - 1) * gantry.step_y_mm() + (o.gantry.height - 1) * px_mm + m;
  return r;
}

}  // namespace

struct SimScan::Impl {
  struct RowLight {
    float gain = 1, offset = 0;
    float gradient_u = 0, gradient_v = 0;  // per pixel
  };

  explicit Impl(const SimOptions& o)
      : options(o),
        px_mm(o.gantry.pixel_size_um / 1000.0),
        table(detail::Hash(o.comb_seed.value_or(o.seed), detail::kStreamTexture)),
        gantry(o),
        comb_rect(CombRect(o, gantry)),
        comb(o.comb, o.comb_seed.value_or(o.seed), &table, comb_rect, px_mm),
        bees(o.bees, o.seed, &table, comb_rect, px_mm) {
    const LightingOptions& l = o.lighting;
    const double base_angle = 2 * std::numbers::pi * detail::ToUnit(detail::Hash(o.seed, detail::kStreamRowLight));
    for (int r = 0; r < o.gantry.rows; ++r) {
      const uint64_t h = detail::Hash(o.seed, detail::kStreamRowLight, static_cast<uint64_t>(r) + 1);
      RowLight rl;
      rl.gain = static_cast<float>(std::exp(l.row_gain_sigma * detail::ToGaussian(detail::Hash(h, 0))));
      rl.offset = static_cast<float>(l.row_offset_sigma * detail::ToGaussian(detail::Hash(h, 1)));
      const double angle = base_angle + 0.7 * detail::ToGaussian(detail::Hash(h, 2));
      rl.gradient_u = static_cast<float>(l.gradient * std::cos(angle) / o.gantry.width);
      rl.gradient_v = static_cast<float>(l.gradient * std::sin(angle) / o.gantry.height);
      row_light.push_back(rl);
    }
    const double sigma = l.blur_sigma_px;
    border = sigma > 0 ? static_cast<int>(std::ceil(3.0 * sigma)) : 0;
    if (border > 0) {
      double sum = 0;
      for (int i = -border; i <= border; ++i) {
        kernel.push_back(static_cast<float>(std::exp(-0.5 * i * i / (sigma * sigma))));
        sum += kernel.back();
      }
      for (float& k : kernel) k = static_cast<float>(k / sum);
    }
  }

  // Separable blur of a (w + 2b) x (h + 2b) canvas into w x h.
  void Blur(const std::vector<float>& canvas, int w, int h, std::vector<float>* tmp_buffer,
            std::vector<float>* out) const {
    const int b = border, W = w + 2 * b, H = h + 2 * b, n = 2 * b + 1;
    std::vector<float>& tmp = *tmp_buffer;
    tmp.resize(static_cast<size_t>(H) * w);
    for (int j = 0; j < H; ++j) {
      const float* src = &canvas[static_cast<size_t>(j) * W];
      float* dst = &tmp[static_cast<size_t>(j) * w];
      for (int i = 0; i < w; ++i) {
        float s = 0.f;
        for (int k = 0; k < n; ++k) s += kernel[k] * src[i + k];
        dst[i] = s;
      }
    }
    out->assign(static_cast<size_t>(w) * h, 0.f);
    for (int j = 0; j < h; ++j) {
      float* dst = &(*out)[static_cast<size_t>(j) * w];
      for (int k = 0; k < n; ++k) {
        const float kk = kernel[k];
        const float* src = &tmp[static_cast<size_t>(j + k) * w];
        for (int i = 0; i < w; ++i) dst[i] += kk * src[i];
      }
    }
  }

  SimOptions options;
  double px_mm;
  detail::NoiseTable table;
  detail::GantryModel gantry;
  detail::RectMm comb_rect;
  detail::CombModel comb;
  detail::BeeColony bees;
  std::vector<RowLight> row_light;
  int border = 0;
  std::vector<float> kernel;
};

SimScan::SimScan(const SimOptions& options) : impl_(std::make_unique<Impl>(options)) {}
SimScan::~SimScan() = default;

size_t SimScan::frame_count() const { return impl_->gantry.frame_count(); }

ScanMeta SimScan::meta() const {
  const SimOptions& o = impl_->options;
  ScanMeta m;
  m.scan_id = o.scan_id;
  m.robot = o.robot;
  m.side = o.side;
  m.pixel_size_um = o.gantry.pixel_size_um;
  m.width = o.gantry.width;
  m.height = o.gantry.height;
  const double s = 1000.0 / o.gantry.pixel_size_um;
  m.mm_to_px = {s, 0.0, 0.0, s};
  return m;
}

int64_t SimScan::frame_timestamp_ns(size_t k) const { return impl_->gantry.frame_timestamp_ns(k); }
Affine2 SimScan::true_pose(size_t k) const { return impl_->gantry.frame(k).pose; }
int SimScan::row_of(size_t k) const { return impl_->gantry.frame(k).row; }
int SimScan::col_of(size_t k) const { return impl_->gantry.frame(k).col; }
double SimScan::frame_time_s(size_t k) const { return impl_->gantry.frame(k).time_s; }
const std::vector<PositionSample>& SimScan::positions() const { return impl_->gantry.reports(); }
const SimOptions& SimScan::options() const { return impl_->options; }
size_t SimScan::bee_count() const { return impl_->bees.size(); }

std::array<double, 2> SimScan::true_position_mm(size_t k) const {
  const auto& f = impl_->gantry.frame(k);
  return {f.x_mm, f.y_mm};
}

std::array<double, 2> SimScan::true_position_at(double time_s) const { return impl_->gantry.TruePosition(time_s); }

cv::Mat SimScan::RenderFrame(size_t k, cv::Mat* heatmap) const {
  cv::Mat image = RenderView(true_pose(k), frame_time_s(k), k, heatmap);
  if (InDirtyPatch(k)) {
    const LightingOptions& l = impl_->options.lighting;
    cv::GaussianBlur(image, image, cv::Size(0, 0), l.dirty_blur_sigma_px, l.dirty_blur_sigma_px, cv::BORDER_REFLECT);
    const double mean = cv::mean(image)[0];
    image.convertTo(image, image.type(), l.dirty_contrast, (1.0 - l.dirty_contrast) * mean);  // haze
    // The sensor's noise comes after the glass: the blur must not remove it.
    cv::Mat noise(image.size(), CV_32F);
    cv::RNG rng(detail::Hash(impl_->options.seed, detail::kStreamRowLight, 0xD127ull + k));
    const double levels = image.depth() == CV_16U ? 257.0 : 1.0;
    rng.fill(noise, cv::RNG::NORMAL, 0.0, l.noise_sigma * levels);
    cv::Mat noisy;
    image.convertTo(noisy, CV_32F);
    noisy += noise;
    noisy.convertTo(image, image.type());
  }
  return image;
}

bool SimScan::InDirtyPatch(size_t k) const {
  const auto& patch = impl_->options.lighting.dirty_patch_mm;
  if (!patch) return false;
  const auto p = true_position_mm(k);
  return p[0] >= (*patch)[0] && p[0] <= (*patch)[2] && p[1] >= (*patch)[1] && p[1] <= (*patch)[3];
}

cv::Mat SimScan::RenderView(const Affine2& pose, double time_s, size_t lighting_frame, cv::Mat* heatmap) const {
  const Impl& m = *impl_;
  const SimOptions& o = m.options;
  const int w = o.gantry.width, h = o.gantry.height, b = m.border;
  const int W = w + 2 * b, H = h + 2 * b;
  lighting_frame = std::min(lighting_frame, frame_count() - 1);

  // Canvas pixel (i, j) is image pixel (i - b, j - b).
  // ... on the comb: world mm less the comb's offset.
  const Affine2 canvas_to_mm = Affine2::Translation(-o.comb.offset_mm[0], -o.comb.offset_mm[1]) *
                               Affine2{m.px_mm, 0, 0, 0, m.px_mm, 0} * pose * Affine2::Translation(-b, -b);
  Scratch& scratch = ThreadScratch();
  std::vector<float>& canvas = scratch.canvas;
  canvas.resize(static_cast<size_t>(W) * H);  // every pixel is written below
  for (int j = 0; j < H; ++j) {
    double x, y;
    canvas_to_mm.Apply(0, j, &x, &y);
    m.comb.RenderRun(x, y, canvas_to_mm.a, canvas_to_mm.c, W, &canvas[static_cast<size_t>(j) * W]);
  }

  std::vector<float>& heat = scratch.heat;
  if (heatmap) heat.assign(canvas.size(), 0.f);
  detail::RectMm box{1e300, 1e300, -1e300, -1e300};
  for (int cj : {0, H - 1}) {
    for (int ci : {0, W - 1}) {
      double x, y;
      canvas_to_mm.Apply(ci, cj, &x, &y);
      box.x0 = std::min(box.x0, x);
      box.y0 = std::min(box.y0, y);
      box.x1 = std::max(box.x1, x);
      box.y1 = std::max(box.y1, y);
    }
  }
  std::vector<detail::BeeState> near;
  m.bees.Near(box, time_s, &near);
  if (!near.empty()) {
    std::vector<float>& color = scratch.work_a;
    std::vector<float>& transmit = scratch.work_b;
    color.assign(canvas.size(), 0.f);
    transmit.assign(canvas.size(), 1.f);
    const detail::BeeLayers layers{color.data(), transmit.data(), heatmap ? heat.data() : nullptr};
    for (const auto& s : near) m.bees.Render(s, canvas_to_mm, W, H, layers);
    for (size_t i = 0; i < canvas.size(); ++i) canvas[i] = color[i] + transmit[i] * canvas[i];
  }

  const std::vector<float>* albedo = &canvas;
  if (b > 0) {
    m.Blur(canvas, w, h, &scratch.work_a, &scratch.work_b);
    albedo = &scratch.work_b;
  }

  // Lighting and sensor.
  const LightingOptions& l = o.lighting;
  const Impl::RowLight& rl = m.row_light[static_cast<size_t>(row_of(lighting_frame))];
  const float flicker = static_cast<float>(
      1.0 + l.frame_gain_sigma * detail::ToGaussian(detail::Hash(o.seed, detail::kStreamFrameGain, lighting_frame)));
  const float gain = 255.f * kExposure * rl.gain * flicker;
  const float cu = 0.5f * (w - 1), cv = 0.5f * (h - 1);
  const float inv_r2 = 1.f / (cu * cu + cv * cv);
  const float vignetting = static_cast<float>(l.vignetting);
  const float noise_sigma = static_cast<float>(l.noise_sigma);
  const uint64_t noise_seed = detail::Hash(o.seed, detail::kStreamSensorNoise, lighting_frame);
  const bool sixteen = o.sixteen_bit;
  cv::Mat out(h, w, sixteen ? CV_16UC1 : CV_8UC1);
  for (int v = 0; v < h; ++v) {
    const float dv = v - cv;
    const float* src = b > 0 ? &(*albedo)[static_cast<size_t>(v) * w] : &canvas[static_cast<size_t>(v) * W];
    uint8_t* row8 = sixteen ? nullptr : out.ptr<uint8_t>(v);
    uint16_t* row16 = sixteen ? out.ptr<uint16_t>(v) : nullptr;
    for (int u = 0; u < w; ++u) {
      const float du = u - cu;
      const float illum = (1.f + rl.gradient_u * du + rl.gradient_v * dv) * (1.f - vignetting * (du * du + dv * dv) * inv_r2);
      float level = gain * illum * src[u] + rl.offset;
      if (noise_sigma > 0.f) {
        // Read noise plus a shot-noise share that grows with the signal.
        const float sigma = noise_sigma * std::sqrt(0.5f + std::max(level, 0.f) * (1.f / 256.f));
        level += sigma * detail::ToGaussianFast(detail::Mix64(noise_seed + static_cast<uint64_t>(v) * w + u));
      }
      if (sixteen) {
        row16[u] = cv::saturate_cast<uint16_t>(level * 257.f);
      } else {
        row8[u] = cv::saturate_cast<uint8_t>(level);
      }
    }
  }
  if (heatmap) {
    heatmap->create(h, w, CV_8UC1);
    for (int v = 0; v < h; ++v) {
      uint8_t* dst = heatmap->ptr<uint8_t>(v);
      const float* src = &heat[static_cast<size_t>(v + b) * W + b];
      for (int u = 0; u < w; ++u) dst[u] = cv::saturate_cast<uint8_t>(255.f * src[u]);
    }
  }
  return out;
}

}  // namespace combwatch::sim
