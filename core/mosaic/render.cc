#include "core/mosaic/render.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <string>
#include <thread>

#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

// Determinants below this are not a camera looking at a comb.
constexpr double kMinDeterminant = 1e-6;
// Below this scale frames are shrunk with area averaging before the warp,
// so a zoomed-out mosaic is not aliased by bilinear sampling.
constexpr double kPreShrinkBelowScale = 0.75;

struct Extent {
  double min_x = std::numeric_limits<double>::infinity(), min_y = min_x;
  double max_x = -std::numeric_limits<double>::infinity(), max_y = max_x;
  void Add(double x, double y) {
    min_x = std::min(min_x, x), max_x = std::max(max_x, x);
    min_y = std::min(min_y, y), max_y = std::max(max_y, y);
  }
};

// Where the corners of a w x h frame go under t, for the pixel centres
// (inset 0) or the pixel areas (inset -0.5).
Extent FrameExtent(const Affine2& t, int w, int h, double inset) {
  Extent e;
  for (const double u : {inset, w - 1 - inset}) {
    for (const double v : {inset, h - 1 - inset}) {
      double x, y;
      t.Apply(u, v, &x, &y);
      e.Add(x, y);
    }
  }
  return e;
}

// The output pixels whose centres fall inside a frame's area extent
// (half-open, so two frames that abut share no pixel), clipped to the canvas.
cv::Rect ReachOnCanvas(const Extent& area, const MosaicCanvas& canvas) {
  constexpr double kEps = 1e-9;
  const double x0 = std::max(0.0, std::ceil(area.min_x - kEps)), y0 = std::max(0.0, std::ceil(area.min_y - kEps));
  const double x1 = std::min(double(canvas.width - 1), std::ceil(area.max_x - kEps) - 1);
  const double y1 = std::min(double(canvas.height - 1), std::ceil(area.max_y - kEps) - 1);
  if (x1 < x0 || y1 < y0) return {};
  return cv::Rect(int(x0), int(y0), int(x1 - x0) + 1, int(y1 - y0) + 1);
}

std::string FrameName(const Scan& scan, size_t k) { return "frames/" + scan.frames[k].file; }

// A loaded frame ready to warp: 8-bit, shrunk for small scales, and one
// replicated pixel of border, because BORDER_TRANSPARENT draws only samples
// whose four bilinear neighbours exist and the frame's outer half pixel would
// be lost; the reach (pixel areas) bounds what is drawn. `to_frame` takes its
// pixels to frame pixels.
struct PreparedFrame {
  cv::Mat image;
  cv::Mat heat;  // the heatmap prepared alike, where the layer uses it and the scan has it
  Affine2 to_frame;
};

// The prepared image of `raw` (8-bit, frame size): shrunk, bordered.
cv::Mat PrepareImage(cv::Mat image, double scale) {
  if (scale < kPreShrinkBelowScale) {
    const int w = std::max(1, int(std::lround(image.cols * scale)));
    const int h = std::max(1, int(std::lround(image.rows * scale)));
    cv::Mat small;
    cv::resize(image, small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    image = small;
  }
  cv::Mat out;
  cv::copyMakeBorder(image, out, 1, 1, 1, 1, cv::BORDER_REPLICATE);
  return out;
}

// Prepared pixel (p, q) -> frame pixel (u, v) for a w x h frame at `scale`.
Affine2 PreparedToFrame(int w, int h, double scale) {
  if (scale >= kPreShrinkBelowScale) return Affine2::Translation(-1, -1);
  const int sw = std::max(1, int(std::lround(w * scale))), sh = std::max(1, int(std::lround(h * scale)));
  const double fx = double(w) / sw, fy = double(h) / sh;
  // small pixel centre (p, q) covers frame pixels around ((p + 0.5) fx - 0.5, ...)
  return Affine2{fx, 0, 0.5 * fx - 0.5, 0, fy, 0.5 * fy - 0.5} * Affine2::Translation(-1, -1);
}

bool UsesHeat(MosaicBlend b) { return b != MosaicBlend::kPlain && b != MosaicBlend::kSeamless; }
bool UsesReservoir(MosaicBlend b) {
  return b == MosaicBlend::kBeeFree || b == MosaicBlend::kViews || b == MosaicBlend::kBeeFreeHeat;
}
bool Corrected(MosaicBlend b) { return b == MosaicBlend::kSeamless || UsesReservoir(b); }

Result<PreparedFrame> PrepareFrame(const Scan& scan, size_t k, double scale, MosaicBlend blend,
                                   const Photometry* photometry) {
  auto loaded = LoadFrameImage(scan, k);
  if (!loaded.ok()) return loaded.error();
  cv::Mat image = std::move(*loaded);
  if (Corrected(blend) && photometry) {
    image = photometry->Correct(k, image);
  } else if (image.depth() == CV_16U) {
    cv::Mat eight;
    image.convertTo(eight, CV_8U, 1.0 / 257.0);
    image = eight;
  }
  PreparedFrame out;
  out.to_frame = PreparedToFrame(image.cols, image.rows, scale);
  if (UsesHeat(blend) && scan.has_heatmaps) {
    auto heat = LoadHeatmap(scan, k);
    if (heat.ok()) out.heat = PrepareImage(*heat, scale);  // a missing heatmap: the view counts as comb
  }
  if (blend == MosaicBlend::kPlainHeat) {
    // The plain layer's choice, carrying its heat instead of its grey level.
    out.image = out.heat.empty() ? PrepareImage(cv::Mat(image.size(), CV_8UC1, cv::Scalar(0)), scale) : out.heat;
    out.heat.release();
    return out;
  }
  out.image = PrepareImage(image, scale);
  return out;
}

// Issue for a frame that could not be read: the loader's message names the file already.
ScanIssue UnreadableFrame(const Scan& scan, size_t k, const Error& error) {
  const std::string path = (scan.dir / "frames" / scan.frames[k].file).string() + ": ";
  std::string message = error.message;
  if (message.rfind(path, 0) == 0) message = message.substr(path.size());
  return ScanIssue{FrameName(scan, k), 0, message + "; frame left out of the mosaic"};
}

// The scans of a layer: its own (part 0) and layer.more.
struct LayerPart {
  const Scan* scan;
  const std::vector<std::optional<Affine2>>* poses;
  const Photometry* photometry;
  uint32_t first_frame;  // frame number of the part's frame 0 among all parts
};

std::vector<LayerPart> PartsOf(const Scan& scan, const MosaicLayer& layer) {
  std::vector<LayerPart> parts{{&scan, &layer.poses, layer.photometry.get(), 0}};
  uint32_t first = uint32_t(scan.frames.size());
  for (const auto& more : layer.more) {
    parts.push_back({more.scan.get(), &more.poses, more.photometry.get(), first});
    first += uint32_t(more.scan->frames.size());
  }
  return parts;
}

struct BandFrame {
  size_t part, k;
  cv::Rect reach;  // canvas rows and columns the frame reaches
};

// The frames of `layer` that reach each band, in capture order (part by part).
std::vector<std::vector<BandFrame>> FramesByBand(const std::vector<LayerPart>& parts, const MosaicCanvas& canvas,
                                                 int band_height) {
  const int bands = (canvas.height + band_height - 1) / band_height;
  std::vector<std::vector<BandFrame>> out(bands);
  for (size_t p = 0; p < parts.size(); ++p) {
    const Scan& scan = *parts[p].scan;
    const auto& poses = *parts[p].poses;
    for (size_t k = 0; k < scan.frames.size() && k < poses.size(); ++k) {
      if (!poses[k] || !DrawablePose(*poses[k])) continue;
      const cv::Rect reach = ReachOnCanvas(
          FrameExtent(canvas.FrameToCanvas(*poses[k]), scan.meta.width, scan.meta.height, -0.5), canvas);
      if (reach.empty()) continue;
      for (int b = reach.y / band_height; b <= (reach.y + reach.height - 1) / band_height; ++b)
        out[b].push_back({p, k, reach});
    }
  }
  return out;
}

// A heat above this (of 255) is a bee: the thesis's 0.2.
constexpr int kBeeHeat = 51;
// Per output pixel: a value and a key per slot (and the heat, for the heat
// layer), the count kept and the count of comb views.
int ReservoirBytesPerPixel(MosaicBlend blend) {
  return (blend == MosaicBlend::kBeeFreeHeat ? 3 : 2) * kBeeFreeSlots + 2;
}

// Deterministic per (pixel, frame) reservoir key in 1..255.
inline uint8_t ReservoirKey(uint32_t x, uint32_t y, uint32_t k) {
  uint32_t h = x * 0x9E3779B1u ^ (y + 0x7F4A7C15u) * 0x85EBCA77u ^ (k + 1u) * 0xC2B2AE3Du;
  h ^= h >> 15;
  h *= 0x2C1B3C6Du;
  h ^= h >> 12;
  return uint8_t(1 + (h >> 24) % 255);
}

// Rows of one band of `layer`: the reservoir of a band stays within composite_band_bytes.
int LayerBandHeight(const MosaicLayer& layer, const MosaicCanvas& canvas, const MosaicOptions& options) {
  if (!UsesReservoir(layer.blend)) return options.band_height_px;
  const int64_t rows = options.composite_band_bytes / (int64_t(canvas.width) * ReservoirBytesPerPixel(layer.blend));
  return int(std::clamp<int64_t>(rows, 16, options.band_height_px));
}

// One band of a layer, composited frame by frame in capture order.
class BandCompositor {
 public:
  BandCompositor(const MosaicLayer& layer, const MosaicCanvas& canvas, const MosaicOptions& options,
                 int frame_w, int frame_h)
      : blend_(layer.blend), width_(canvas.width), background_(options.background) {
    if (blend_ == MosaicBlend::kPlain || blend_ == MosaicBlend::kPlainHeat) return;
    // The feather of a prepared frame: 0 at the frame's edge, 1 past the ramp.
    const cv::Mat probe = PrepareImage(cv::Mat(frame_h, frame_w, CV_8UC1, cv::Scalar(0)), canvas.scale);
    const Affine2 to_frame = PreparedToFrame(frame_w, frame_h, canvas.scale);
    const double ramp = options.feather_share * std::min(frame_w, frame_h);
    alpha_.create(probe.size(), CV_8UC1);
    for (int q = 0; q < alpha_.rows; ++q)
      for (int p = 0; p < alpha_.cols; ++p) {
        double u, v;
        to_frame.Apply(p, q, &u, &v);
        const double ax = std::clamp(std::min(u + 0.5, frame_w - 0.5 - u) / ramp, 0.0, 1.0);
        const double ay = std::clamp(std::min(v + 0.5, frame_h - 0.5 - v) / ramp, 0.0, 1.0);
        alpha_.at<uint8_t>(q, p) = uint8_t(std::lround(255 * ax * ay));
      }
  }

  void Begin(int y0, int rows) {
    y0_ = y0;
    band_.create(rows, width_, CV_8UC1);
    band_.setTo(cv::Scalar(background_));
    const size_t px = size_t(rows) * width_;
    if (blend_ == MosaicBlend::kSeamless) covered_.assign(px, 0);
    if (UsesReservoir(blend_)) {
      value_.assign(kBeeFreeSlots * px, 0);
      key_.assign(kBeeFreeSlots * px, 0);
      if (blend_ == MosaicBlend::kBeeFreeHeat) heat_.assign(kBeeFreeSlots * px, 0);
      filled_.assign(px, 0);
      clear_.assign(px, 0);
    }
  }

  // Draws a prepared frame into roi (band coordinates); m takes prepared pixels to roi pixels.
  void Draw(const PreparedFrame& frame, const Affine2& m, const cv::Rect& roi, size_t k) {
    const cv::Matx23d forward(m.a, m.b, m.tx, m.c, m.d, m.ty);
    if (blend_ == MosaicBlend::kPlain || blend_ == MosaicBlend::kPlainHeat) {
      cv::Mat target = band_(roi);
      // BORDER_TRANSPARENT leaves pixels the frame does not cover as they are.
      cv::warpAffine(frame.image, target, forward, roi.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
      return;
    }
    cv::warpAffine(frame.image, image_, forward, roi.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    cv::warpAffine(alpha_, weight_, forward, roi.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    const bool heat = !frame.heat.empty();
    if (heat) cv::warpAffine(frame.heat, heatmap_, forward, roi.size(), cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    const size_t px = size_t(band_.rows) * width_;
    for (int r = 0; r < roi.height; ++r) {
      const uint8_t* src = image_.ptr<uint8_t>(r);
      const uint8_t* a = weight_.ptr<uint8_t>(r);
      const uint8_t* h = heat ? heatmap_.ptr<uint8_t>(r) : nullptr;
      const size_t row0 = size_t(roi.y + r) * width_ + roi.x;
      uint8_t* dst = band_.ptr<uint8_t>(roi.y + r) + roi.x;
      if (blend_ == MosaicBlend::kSeamless) {
        uint8_t* cov = &covered_[row0];
        for (int c = 0; c < roi.width; ++c) {
          if (a[c] == 0) continue;
          if (!cov[c]) {
            dst[c] = src[c], cov[c] = 1;
          } else {
            dst[c] = uint8_t((dst[c] * (255 - a[c]) + src[c] * a[c] + 127) / 255);
          }
        }
        continue;
      }
      const uint32_t y = uint32_t(y0_ + roi.y + r);
      for (int c = 0; c < roi.width; ++c) {
        if (a[c] == 0) continue;
        const size_t i = row0 + c;
        const bool bee = h && h[c] > kBeeHeat;
        if (!bee && clear_[i] < 255) ++clear_[i];
        // A view at the feather's edge counts half, a bee never beats comb.
        uint8_t key = bee ? 0 : ReservoirKey(uint32_t(roi.x + c), y, uint32_t(k));
        if (!bee && a[c] < 128) key = uint8_t(1 + key / 2);
        const uint8_t heat_value = h ? h[c] : 0;
        int slot = filled_[i];
        if (slot < kBeeFreeSlots) {
          ++filled_[i];
        } else {
          slot = 0;
          for (int s = 1; s < kBeeFreeSlots; ++s)
            if (key_[s * px + i] < key_[slot * px + i]) slot = s;
          if (key <= key_[slot * px + i]) continue;
        }
        value_[slot * px + i] = src[c], key_[slot * px + i] = key;
        if (!heat_.empty()) heat_[slot * px + i] = heat_value;
      }
    }
  }

  // The views layer of the reservoir of this band (after Draw, with or without Finish).
  const cv::Mat& Views() {
    views_band_.create(band_.size(), CV_8UC1);
    views_band_.setTo(cv::Scalar(background_));
    const size_t px = size_t(band_.rows) * width_;
    for (size_t i = 0; i < px && UsesReservoir(blend_); ++i)
      if (filled_[i] > 0) views_band_.ptr<uint8_t>(int(i / width_))[i % width_] = uint8_t(std::min(255, 32 * clear_[i]));
    return views_band_;
  }

  const cv::Mat& Finish() {
    if (!UsesReservoir(blend_)) return band_;
    if (blend_ == MosaicBlend::kViews) return Views();
    const size_t px = size_t(band_.rows) * width_;
    for (size_t i = 0; i < px; ++i) {
      const int n = filled_[i];
      if (n == 0) continue;
      uint8_t* out = band_.ptr<uint8_t>(int(i / width_)) + i % width_;
      // The median of the comb views kept, or of the bee views where there is no comb view.
      std::array<std::pair<uint8_t, uint8_t>, kBeeFreeSlots> kept;
      int m = 0;
      for (int s = 0; s < n; ++s)
        if (key_[s * px + i] > 0) kept[m++] = {value_[s * px + i], heat_.empty() ? uint8_t(0) : heat_[s * px + i]};
      if (m == 0)
        for (int s = 0; s < n; ++s) kept[m++] = {value_[s * px + i], heat_.empty() ? uint8_t(0) : heat_[s * px + i]};
      for (int a = 1; a < m; ++a)  // insertion sort of at most kBeeFreeSlots
        for (int b = a; b > 0 && kept[b] < kept[b - 1]; --b) std::swap(kept[b], kept[b - 1]);
      const auto& median = kept[(m - 1) / 2];
      *out = blend_ == MosaicBlend::kBeeFreeHeat ? median.second : median.first;
    }
    return band_;
  }

 private:
  MosaicBlend blend_;
  int width_, background_;
  int y0_ = 0;
  cv::Mat alpha_, band_, views_band_, image_, weight_, heatmap_;
  std::vector<uint8_t> covered_, value_, key_, heat_, filled_, clear_;
};

}  // namespace

Affine2 MosaicCanvas::FrameToCanvas(const Affine2& pose) const {
  return Affine2{scale * pose.a, scale * pose.b, scale * (pose.tx - origin_x),
                 scale * pose.c, scale * pose.d, scale * (pose.ty - origin_y)};
}

bool DrawablePose(const Affine2& pose) {
  for (const double p : pose.ToArray())
    if (!std::isfinite(p)) return false;
  return std::abs(pose.Determinant()) >= kMinDeterminant;
}

Result<MosaicCanvas> PlanCanvas(const Scan& scan, const std::vector<MosaicLayer>& layers,
                                const MosaicOptions& options) {
  const double s = options.scale;
  Extent world;
  // The frame farthest from the first drawn one, to name in a size error.
  std::optional<std::array<double, 2>> first;
  double farthest_distance = -1;
  std::string farthest;
  for (const auto& layer : layers) {
    for (const LayerPart& part : PartsOf(scan, layer)) {
      const Scan& sc = *part.scan;
      const auto& poses = *part.poses;
      for (size_t k = 0; k < sc.frames.size() && k < poses.size(); ++k) {
        if (!poses[k] || !DrawablePose(*poses[k])) continue;
        const Extent e = FrameExtent(*poses[k], sc.meta.width, sc.meta.height, 0.0);
        world.Add(e.min_x, e.min_y);
        world.Add(e.max_x, e.max_y);
        const std::array<double, 2> t = {poses[k]->tx, poses[k]->ty};
        if (!first) first = t;
        const double d = std::hypot(t[0] - (*first)[0], t[1] - (*first)[1]);
        if (d > farthest_distance) {
          farthest_distance = d;
          farthest = "frame " + std::to_string(sc.frames[k].index) + " of layer '" + layer.name + "' at (" +
                     std::to_string(t[0]) + ", " + std::to_string(t[1]) + ")";
        }
      }
    }
  }
  if (!first) return Error{"mosaic: no frame has a drawable pose in any layer"};
  MosaicCanvas c;
  c.scale = s;
  // Output pixel centres on whole world pixels / s, so that at scale 1 a
  // frame at an integer translation is copied without resampling.
  c.origin_x = std::floor(world.min_x * s) / s;
  c.origin_y = std::floor(world.min_y * s) / s;
  const double w = std::floor((world.max_x - c.origin_x) * s) + 1;
  const double h = std::floor((world.max_y - c.origin_y) * s) + 1;
  const double side_limit = double(options.max_canvas_side_px);
  if (w > side_limit || h > side_limit || w * h > double(options.max_canvas_pixels)) {
    return Error{"mosaic: the canvas would be " + std::to_string(int64_t(w)) + " x " + std::to_string(int64_t(h)) +
                 " px (limits " + std::to_string(options.max_canvas_side_px) + " px a side, " +
                 std::to_string(options.max_canvas_pixels) + " px); check the poses, e.g. " + farthest};
  }
  c.width = int(w);
  c.height = int(h);
  return c;
}

size_t CountLayerDraws(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                       const MosaicOptions& options) {
  size_t n = 0;
  for (const auto& band : FramesByBand(PartsOf(scan, layer), canvas, LayerBandHeight(layer, canvas, options)))
    n += band.size();
  return n;
}

Result<LayerRender> RenderLayer(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                                const MosaicOptions& options, const BandSink& sink,
                                const std::function<void()>& on_draw, const BandSink& views_sink) {
  const std::vector<LayerPart> parts = PartsOf(scan, layer);
  LayerRender render;
  for (const LayerPart& part : parts) {
    const Scan& sc = *part.scan;
    if (part.poses->size() != sc.frames.size())
      return Error{"mosaic: layer '" + layer.name + "' has " + std::to_string(part.poses->size()) + " poses for " +
                   std::to_string(sc.frames.size()) + " frames of " + sc.dir.string()};
    if (sc.meta.width != scan.meta.width || sc.meta.height != scan.meta.height)
      return Error{"mosaic: layer '" + layer.name + "': the frames of " + sc.dir.string() + " are not " +
                   std::to_string(scan.meta.width) + " x " + std::to_string(scan.meta.height)};
    for (size_t k = 0; k < sc.frames.size(); ++k) {
      if ((*part.poses)[k] && !DrawablePose(*(*part.poses)[k]))
        render.issues.push_back({FrameName(sc, k), 0,
                                 "layer '" + layer.name + "': pose of frame " + std::to_string(sc.frames[k].index) +
                                     " is not finite or singular; frame left out"});
    }
  }
  const int band_height = LayerBandHeight(layer, canvas, options);
  const auto bands = FramesByBand(parts, canvas, band_height);
  std::vector<std::vector<bool>> drawn, unreadable;
  for (const LayerPart& part : parts) {
    drawn.emplace_back(part.scan->frames.size(), false);
    unreadable.emplace_back(part.scan->frames.size(), false);
  }
  const size_t threads = size_t(std::max(1, options.threads));
  const size_t chunk_size = threads == 1 ? 1 : 2 * threads;
  BandCompositor compositor(layer, canvas, options, scan.meta.width, scan.meta.height);
  for (size_t b = 0; b < bands.size(); ++b) {
    const int y0 = int(b) * band_height;
    const int rows = std::min(band_height, canvas.height - y0);
    compositor.Begin(y0, rows);
    std::vector<BandFrame> todo;
    for (const auto& f : bands[b])
      if (!unreadable[f.part][f.k]) todo.push_back(f);
    for (size_t start = 0; start < todo.size(); start += chunk_size) {
      const size_t n = std::min(chunk_size, todo.size() - start);
      std::vector<std::optional<Result<PreparedFrame>>> prepared(n);
      auto prepare = [&](size_t i) {
        const BandFrame& f = todo[start + i];
        prepared[i].emplace(PrepareFrame(*parts[f.part].scan, f.k, canvas.scale, layer.blend, parts[f.part].photometry));
      };
      if (n == 1) {
        prepare(0);
      } else {
        std::vector<std::thread> pool;
        for (size_t t = 0; t < std::min(threads, n); ++t)
          pool.emplace_back([&, t] {
            for (size_t i = t; i < n; i += threads) prepare(i);
          });
        for (auto& th : pool) th.join();
      }
      // Drawn in capture order, so a later frame covers an earlier one.
      for (size_t i = 0; i < n; ++i) {
        const BandFrame& f = todo[start + i];
        const LayerPart& part = parts[f.part];
        const Result<PreparedFrame>& frame = *prepared[i];
        if (!frame.ok()) {
          unreadable[f.part][f.k] = true;
          render.issues.push_back(UnreadableFrame(*part.scan, f.k, frame.error()));
          if (on_draw) on_draw();
          continue;
        }
        const int top = std::max(f.reach.y, y0), bottom = std::min(f.reach.y + f.reach.height, y0 + rows);
        if (top < bottom) {
          const cv::Rect roi(f.reach.x, top - y0, f.reach.width, bottom - top);
          // prepared pixels -> frame -> canvas -> this ROI of the band
          const Affine2 m = Affine2::Translation(-roi.x, -top) * canvas.FrameToCanvas(*(*part.poses)[f.k]) *
                            frame->to_frame;
          compositor.Draw(*frame, m, roi, part.first_frame + f.k);
          drawn[f.part][f.k] = true;
        }
        if (on_draw) on_draw();
      }
    }
    Status st = sink(y0, compositor.Finish());
    if (!st.ok()) return st.error();
    if (views_sink && layer.blend == MosaicBlend::kBeeFree) {
      st = views_sink(y0, compositor.Views());
      if (!st.ok()) return st.error();
    }
  }
  for (const auto& d : drawn) render.frames_drawn += size_t(std::count(d.begin(), d.end(), true));
  return render;
}

Result<cv::Mat> RenderImage(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                            const MosaicOptions& options, LayerRender* render) {
  cv::Mat image(canvas.height, canvas.width, CV_8UC1);
  auto done = RenderLayer(scan, layer, canvas, options, [&](int y, const cv::Mat& band) -> Status {
    band.copyTo(image(cv::Rect(0, y, band.cols, band.rows)));
    return Status::Ok();
  });
  if (!done.ok()) return done.error();
  if (render) *render = std::move(*done);
  return image;
}

}  // namespace combwatch
