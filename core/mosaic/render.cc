#include "core/mosaic/render.h"

#include <algorithm>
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
  Affine2 to_frame;
};

Result<PreparedFrame> PrepareFrame(const Scan& scan, size_t k, double scale) {
  auto loaded = LoadFrameImage(scan, k);
  if (!loaded.ok()) return loaded.error();
  cv::Mat image = std::move(*loaded);
  if (image.depth() == CV_16U) {
    cv::Mat eight;
    image.convertTo(eight, CV_8U, 1.0 / 257.0);
    image = eight;
  }
  // prepared pixel (p, q) -> frame pixel (u, v)
  Affine2 to_frame = Affine2::Translation(-1, -1);
  if (scale < kPreShrinkBelowScale) {
    const int w = std::max(1, int(std::lround(image.cols * scale)));
    const int h = std::max(1, int(std::lround(image.rows * scale)));
    const double fx = double(image.cols) / w, fy = double(image.rows) / h;
    cv::Mat small;
    cv::resize(image, small, cv::Size(w, h), 0, 0, cv::INTER_AREA);
    image = small;
    // small pixel centre (p, q) covers frame pixels around ((p + 0.5) fx - 0.5, ...)
    to_frame = Affine2{fx, 0, 0.5 * fx - 0.5, 0, fy, 0.5 * fy - 0.5} * Affine2::Translation(-1, -1);
  }
  PreparedFrame out;
  cv::copyMakeBorder(image, out.image, 1, 1, 1, 1, cv::BORDER_REPLICATE);
  out.to_frame = to_frame;
  return out;
}

// Issue for a frame that could not be read: the loader's message names the file already.
ScanIssue UnreadableFrame(const Scan& scan, size_t k, const Error& error) {
  const std::string path = (scan.dir / "frames" / scan.frames[k].file).string() + ": ";
  std::string message = error.message;
  if (message.rfind(path, 0) == 0) message = message.substr(path.size());
  return ScanIssue{FrameName(scan, k), 0, message + "; frame left out of the mosaic"};
}

struct BandFrame {
  size_t k;
  cv::Rect reach;  // canvas rows and columns the frame reaches
};

// The frames of `layer` that reach each band, in capture order.
std::vector<std::vector<BandFrame>> FramesByBand(const Scan& scan, const MosaicLayer& layer,
                                                 const MosaicCanvas& canvas, int band_height) {
  const int bands = (canvas.height + band_height - 1) / band_height;
  std::vector<std::vector<BandFrame>> out(bands);
  for (size_t k = 0; k < scan.frames.size() && k < layer.poses.size(); ++k) {
    if (!layer.poses[k] || !DrawablePose(*layer.poses[k])) continue;
    const cv::Rect reach = ReachOnCanvas(
        FrameExtent(canvas.FrameToCanvas(*layer.poses[k]), scan.meta.width, scan.meta.height, -0.5), canvas);
    if (reach.empty()) continue;
    for (int b = reach.y / band_height; b <= (reach.y + reach.height - 1) / band_height; ++b)
      out[b].push_back({k, reach});
  }
  return out;
}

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
    for (size_t k = 0; k < scan.frames.size() && k < layer.poses.size(); ++k) {
      if (!layer.poses[k] || !DrawablePose(*layer.poses[k])) continue;
      const Extent e = FrameExtent(*layer.poses[k], scan.meta.width, scan.meta.height, 0.0);
      world.Add(e.min_x, e.min_y);
      world.Add(e.max_x, e.max_y);
      const std::array<double, 2> t = {layer.poses[k]->tx, layer.poses[k]->ty};
      if (!first) first = t;
      const double d = std::hypot(t[0] - (*first)[0], t[1] - (*first)[1]);
      if (d > farthest_distance) {
        farthest_distance = d;
        farthest = "frame " + std::to_string(scan.frames[k].index) + " of layer '" + layer.name + "' at (" +
                   std::to_string(t[0]) + ", " + std::to_string(t[1]) + ")";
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
  for (const auto& band : FramesByBand(scan, layer, canvas, options.band_height_px)) n += band.size();
  return n;
}

Result<LayerRender> RenderLayer(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                                const MosaicOptions& options, const BandSink& sink,
                                const std::function<void()>& on_draw) {
  if (layer.poses.size() != scan.frames.size())
    return Error{"mosaic: layer '" + layer.name + "' has " + std::to_string(layer.poses.size()) +
                 " poses for " + std::to_string(scan.frames.size()) + " frames"};
  LayerRender render;
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    if (layer.poses[k] && !DrawablePose(*layer.poses[k]))
      render.issues.push_back({FrameName(scan, k), 0,
                               "layer '" + layer.name + "': pose of frame " + std::to_string(scan.frames[k].index) +
                                   " is not finite or singular; frame left out"});
  }
  const int band_height = options.band_height_px;
  const auto bands = FramesByBand(scan, layer, canvas, band_height);
  std::vector<bool> drawn(scan.frames.size(), false), unreadable(scan.frames.size(), false);
  const size_t threads = size_t(std::max(1, options.threads));
  const size_t chunk_size = threads == 1 ? 1 : 2 * threads;
  cv::Mat band_buffer;
  for (size_t b = 0; b < bands.size(); ++b) {
    const int y0 = int(b) * band_height;
    const int rows = std::min(band_height, canvas.height - y0);
    band_buffer.create(rows, canvas.width, CV_8UC1);
    band_buffer.setTo(cv::Scalar(options.background));
    std::vector<BandFrame> todo;
    for (const auto& f : bands[b])
      if (!unreadable[f.k]) todo.push_back(f);
    for (size_t start = 0; start < todo.size(); start += chunk_size) {
      const size_t n = std::min(chunk_size, todo.size() - start);
      std::vector<std::optional<Result<PreparedFrame>>> prepared(n);
      auto prepare = [&](size_t i) { prepared[i].emplace(PrepareFrame(scan, todo[start + i].k, canvas.scale)); };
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
        const Result<PreparedFrame>& frame = *prepared[i];
        if (!frame.ok()) {
          unreadable[f.k] = true;
          render.issues.push_back(UnreadableFrame(scan, f.k, frame.error()));
          if (on_draw) on_draw();
          continue;
        }
        const int top = std::max(f.reach.y, y0), bottom = std::min(f.reach.y + f.reach.height, y0 + rows);
        if (top < bottom) {
          const cv::Rect roi(f.reach.x, top - y0, f.reach.width, bottom - top);
          // prepared pixels -> frame -> canvas -> this ROI of the band
          const Affine2 m = Affine2::Translation(-roi.x, -top) * canvas.FrameToCanvas(*layer.poses[f.k]) *
                            frame->to_frame;
          const cv::Matx23d forward(m.a, m.b, m.tx, m.c, m.d, m.ty);
          cv::Mat target = band_buffer(roi);
          // BORDER_TRANSPARENT leaves pixels the frame does not cover as they are.
          cv::warpAffine(frame->image, target, forward, roi.size(), cv::INTER_LINEAR, cv::BORDER_TRANSPARENT);
          drawn[f.k] = true;
        }
        if (on_draw) on_draw();
      }
    }
    Status st = sink(y0, band_buffer);
    if (!st.ok()) return st.error();
  }
  render.frames_drawn = size_t(std::count(drawn.begin(), drawn.end(), true));
  return render;
}

}  // namespace combwatch
