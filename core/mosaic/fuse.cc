#include "core/mosaic/fuse.h"

#include <algorithm>
#include <cmath>

#include <opencv2/imgproc.hpp>

#include "core/image/preprocess.h"
#include "core/mosaic/render.h"
#include "core/registration/klt.h"

namespace combwatch {
namespace {

// Registration scale limits: finer than half resolution only repeats the
// texture the KLT already has; coarser than 1/64 leaves a comb cell a pixel.
constexpr double kMaxRegisterScale = 0.5, kMinRegisterScale = 1.0 / 64;
// High-pass of the phase correlation, mosaic px: keeps the cells' content,
// drops the lighting.
constexpr double kPhaseHighPassSigma = 4.0;
// Covered pixels this close (mosaic px) to uncovered canvas do not count:
// the mosaic's outline is not comb.
constexpr int kEdgeErodePx = 3;
// Views of a point each scan keeps at least in the fused layer.
constexpr int kMinViewsPerScan = 4;
// A grey line needs this spread of levels (variance, levels^2) and lands in this gain range.
constexpr double kMinGreyVariance = 1.0;
constexpr double kGreyGainRange[2] = {0.5, 2.0};
// Fewer overlap samples than this fit no grey line.
constexpr size_t kMinGreySamples = 100;

struct LowRes {
  cv::Mat image;    // CV_8UC1, 0 where no frame is
  cv::Mat covered;  // CV_8UC1, 255 where a frame is (eroded)
  MosaicCanvas canvas;
};

Result<LowRes> RenderLowRes(const FuseInput& in, const std::shared_ptr<const Photometry>& photometry, double scale,
                            int threads, std::vector<ScanIssue>* issues) {
  MosaicLayer layer;
  layer.name = "register";
  layer.poses = in.poses;
  layer.blend = MosaicBlend::kBeeFree;
  layer.photometry = photometry;
  MosaicOptions o;
  o.scale = scale;
  o.write_page = false;
  o.threads = threads;
  auto canvas = PlanCanvas(*in.scan, {layer}, o);
  if (!canvas.ok()) return Error{in.name + ": " + canvas.error().message};
  LowRes out;
  out.canvas = *canvas;
  LayerRender render;
  auto image = RenderImage(*in.scan, layer, *canvas, o, &render);
  if (!image.ok()) return Error{in.name + ": " + image.error().message};
  out.image = std::move(*image);
  if (issues) issues->insert(issues->end(), render.issues.begin(), render.issues.end());
  // Coverage: the bee-free layer draws 0 only where no frame is (corrected
  // comb is never exactly black over a region); eroded so the outline does not count.
  out.covered = out.image > 0;
  cv::erode(out.covered, out.covered, cv::Mat(), cv::Point(-1, -1), kEdgeErodePx);
  return out;
}

// World px -> mosaic px of a canvas.
Affine2 WorldToCanvas(const MosaicCanvas& c) {
  return Affine2{c.scale, 0, -c.scale * c.origin_x, 0, c.scale, -c.scale * c.origin_y};
}

// High-passed, zero outside the coverage, on a w x h float canvas.
cv::Mat PhaseInput(const LowRes& l, cv::Size size) {
  cv::Mat f, blurred;
  l.image.convertTo(f, CV_32F);
  cv::GaussianBlur(f, blurred, cv::Size(0, 0), kPhaseHighPassSigma);
  f -= blurred;
  f.setTo(0, l.covered == 0);
  cv::Mat out(size, CV_32F, cv::Scalar(0));
  f.copyTo(out(cv::Rect(0, 0, f.cols, f.rows)));
  return out;
}

// Huber IRLS line v_first = gain * v_other + offset; robust RMS of the rest.
// False (and nothing set) when the samples do not determine a line: less
// than a grey level of spread, or a gain outside kGreyGainRange.
bool GreyLine(const std::vector<std::pair<float, float>>& samples, double* gain, double* offset, double* rms) {
  double a = 1, b = 0;
  auto mad = [&](double aa, double bb) {
    std::vector<double> e(samples.size());
    for (size_t i = 0; i < samples.size(); ++i) e[i] = samples[i].first - (aa * samples[i].second + bb);
    return RobustRms(e);
  };
  for (int it = 0; it < 8; ++it) {
    const double c = 1.345 * std::max(0.5, mad(a, b));
    double sw = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (const auto& [y, x] : samples) {
      const double r = std::abs(y - (a * x + b));
      const double w = r <= c ? 1.0 : c / r;
      sw += w, sx += w * x, sy += w * y, sxx += w * x * x, sxy += w * x * y;
    }
    const double det = sw * sxx - sx * sx;  // sw^2 times the weighted variance of x
    if (!(det >= sw * sw * kMinGreyVariance)) return false;
    a = (sw * sxy - sx * sy) / det;
    b = (sy - a * sx) / sw;
  }
  if (!std::isfinite(a) || !std::isfinite(b) || a < kGreyGainRange[0] || a > kGreyGainRange[1]) return false;
  *gain = a, *offset = b, *rms = mad(a, b);
  return true;
}

}  // namespace

bool FuseOptions::IsValid(std::string* error) const {
  if (!(register_pixels >= 1e4)) return *error = "fuse register_pixels must be at least 10000", false;
  if (composite_views < 0) return *error = "fuse composite_views must not be negative", false;
  if (threads < 1) return *error = "fuse threads must be at least 1", false;
  return photometry.IsValid(error);
}

Result<FuseResult> FuseMaps(const std::vector<FuseInput>& inputs, const FuseOptions& options,
                            std::vector<ScanIssue>* issues) {
  std::string why;
  if (!options.IsValid(&why)) return Error{why};
  if (inputs.size() < 2) return Error{"fuse needs at least two maps"};
  for (const auto& in : inputs) {
    if (!in.scan || in.poses.size() != in.scan->frames.size())
      return Error{in.name + ": the poses do not match the scan's frames"};
    if (in.scan->meta.width != inputs[0].scan->meta.width || in.scan->meta.height != inputs[0].scan->meta.height)
      return Error{in.name + ": frames of another size than " + inputs[0].name + "'s; not one camera"};
  }
  // The frames the composites draw (ThinPoses), their photometry per scan,
  // and the common registration scale.
  // Each scan is thinned to its share of composite_views, so that the fused
  // layer keeps about as many views of a point as one scan's composite and
  // costs about as much to draw (at least kMinViewsPerScan, for the bees).
  const int views = options.composite_views <= 0
                        ? 0
                        : std::max(kMinViewsPerScan, (options.composite_views + int(inputs.size()) - 1) /
                                                         int(inputs.size()));
  std::vector<FuseInput> thinned = inputs;
  for (auto& in : thinned) in.poses = ThinPoses(in.poses, in.scan->meta.width, in.scan->meta.height, views);
  // A later map that cannot be drawn is a failure of that map, not of the fusion.
  std::vector<std::string> failure(inputs.size());
  std::vector<std::shared_ptr<const Photometry>> photometry(inputs.size());
  double scale = kMaxRegisterScale;
  for (size_t m = 0; m < thinned.size(); ++m) {
    const FuseInput& in = thinned[m];
    PhotometryOptions po = options.photometry;
    po.threads = options.threads;
    auto p = EstimatePhotometry(*in.scan, in.poses, po, issues);
    MosaicLayer probe;
    probe.name = "probe";
    probe.poses = in.poses;
    MosaicOptions o;
    o.write_page = false;
    auto full = p.ok() ? PlanCanvas(*in.scan, {probe}, o) : Result<MosaicCanvas>(p.error());
    if (!full.ok()) {
      if (m == 0) return Error{in.name + ": " + full.error().message};
      failure[m] = full.error().message;
      continue;
    }
    photometry[m] = std::make_shared<const Photometry>(std::move(*p));
    scale = std::min(scale, std::sqrt(options.register_pixels / (double(full->width) * full->height)));
  }
  scale = std::max(scale, kMinRegisterScale);

  std::vector<LowRes> low(inputs.size());
  for (size_t m = 0; m < inputs.size(); ++m) {
    if (!failure[m].empty()) continue;
    auto l = RenderLowRes(thinned[m], photometry[m], scale, options.threads, issues);
    if (!l.ok()) {
      if (m == 0) return l.error();
      failure[m] = l.error().message;
      continue;
    }
    low[m] = std::move(*l);
  }

  PreprocessOptions prep;
  prep.levels = 3;
  auto prepare = [&](const LowRes& l) {
    cv::Mat weight;
    l.covered.convertTo(weight, CV_32F, 1.0 / 255.0);
    return PrepareFrame(l.image, weight, prep);
  };
  auto first = prepare(low[0]);
  if (!first.ok()) return Error{inputs[0].name + ": " + first.error().message};

  FuseResult result;
  result.scans.resize(inputs.size());
  const Affine2 canvas0_to_world = WorldToCanvas(low[0].canvas).Inverse();
  for (size_t m = 0; m < inputs.size(); ++m) {
    FusedScan& f = result.scans[m];
    f.name = inputs[m].name;
    f.register_scale = scale;
    f.photometry = photometry[m];
    if (m == 0) {
      f.registered = true;
      f.overlap_share = 1;
      continue;
    }
    if (!failure[m].empty()) {
      f.failure = failure[m];
      continue;
    }
    // Start: world identity, moved by the phase correlation of the two mosaics.
    const Affine2 identity_start = WorldToCanvas(low[0].canvas) * WorldToCanvas(low[m].canvas).Inverse();
    const cv::Size size(cv::getOptimalDFTSize(std::max(low[0].image.cols, low[m].image.cols)),
                        cv::getOptimalDFTSize(std::max(low[0].image.rows, low[m].image.rows)));
    // Im placed by the identity start on I0's grid, so the correlation sees only the residual offset.
    cv::Mat placed;
    const Affine2& t = identity_start;
    cv::warpAffine(low[m].image, placed, cv::Matx23d(t.a, t.b, t.tx, t.c, t.d, t.ty), low[0].image.size(),
                   cv::INTER_LINEAR, cv::BORDER_CONSTANT);
    LowRes placed_low{placed, placed > 0, low[0].canvas};
    cv::erode(placed_low.covered, placed_low.covered, cv::Mat(), cv::Point(-1, -1), kEdgeErodePx);
    cv::Mat window;
    double response = 0;
    const cv::Point2d shift = cv::phaseCorrelate(PhaseInput(low[0], size), PhaseInput(placed_low, size), window,
                                                 &response);
    // phaseCorrelate(a, b) gives d with b(x + d) = a(x): a point of I0 at x lies at x + d in the placed Im.
    f.phase_response = response;
    f.phase_shift_px[0] = -shift.x / scale;
    f.phase_shift_px[1] = -shift.y / scale;
    const Affine2 start = Affine2::Translation(-shift.x, -shift.y) * identity_start;
    auto other = prepare(low[m]);
    if (!other.ok()) {
      f.failure = other.error().message;
      continue;
    }
    KltOptions klt;
    klt.levels = 3;
    klt.max_iterations = 150;
    const KltResult r = RegisterPair(*first, *other, start, klt);
    f.iterations = r.iterations;
    f.e_grad = r.e_grad;
    f.predicted_error_px = r.predicted_error_px / scale;
    f.overlap_share = r.overlap_share;
    if (!r.success) {
      f.failure = "the mosaics do not register (" + r.failure + ")";
      continue;
    }
    f.registered = true;
    f.to_first = canvas0_to_world * r.T * WorldToCanvas(low[m].canvas);
    // Grey lines over the registered overlap: one for the whole map, then one
    // per frame over its footprint (the lighting of a scan differs between
    // its rows and across a frame), where the footprint has enough samples.
    const Affine2 back = r.T.Inverse();  // I0 px -> Im px
    auto collect = [&](const cv::Rect& box, int stride, std::vector<std::pair<float, float>>* samples) {
      for (int y = box.y; y < box.y + box.height; y += stride)
        for (int x = box.x; x < box.x + box.width; x += stride) {
          if (!low[0].covered.at<uint8_t>(y, x)) continue;
          double u, v;
          back.Apply(x, y, &u, &v);
          const int iu = int(std::lround(u)), iv = int(std::lround(v));
          if (iu < 0 || iv < 0 || iu >= low[m].image.cols || iv >= low[m].image.rows) continue;
          if (!low[m].covered.at<uint8_t>(iv, iu)) continue;
          samples->emplace_back(float(low[0].image.at<uint8_t>(y, x)), float(low[m].image.at<uint8_t>(iv, iu)));
        }
    };
    const cv::Rect whole(0, 0, low[0].image.cols, low[0].image.rows);
    std::vector<std::pair<float, float>> samples;
    collect(whole, std::max(1, int(std::sqrt(double(low[0].image.total()) / 200000.0))), &samples);
    if (samples.size() < kMinGreySamples || !GreyLine(samples, &f.grey_gain, &f.grey_offset, &f.residual_grey)) {
      // Registered, but the grey levels cannot be matched: drawn in its own levels, and said.
      f.grey_matched = false;
      continue;
    }
    auto folded = std::make_shared<Photometry>(*photometry[m]);
    const Affine2 world_m_to_canvas0 = WorldToCanvas(low[0].canvas) * f.to_first;
    const int fw = inputs[m].scan->meta.width, fh = inputs[m].scan->meta.height;
    std::vector<double> residuals;
    for (size_t k = 0; k < folded->frames.size(); ++k) {
      Photometry::Frame& frame = folded->frames[k];
      frame.out_scale = f.grey_gain, frame.out_shift = f.grey_offset;
      if (!thinned[m].poses[k]) continue;
      const Affine2 to_canvas = world_m_to_canvas0 * *thinned[m].poses[k];
      double x0 = 1e300, y0 = 1e300, x1 = -1e300, y1 = -1e300;
      for (const double u : {0.0, double(fw - 1)})
        for (const double v : {0.0, double(fh - 1)}) {
          double x, y;
          to_canvas.Apply(u, v, &x, &y);
          x0 = std::min(x0, x), y0 = std::min(y0, y), x1 = std::max(x1, x), y1 = std::max(y1, y);
        }
      const cv::Rect box = cv::Rect(cv::Point(int(std::floor(x0)), int(std::floor(y0))),
                                    cv::Point(int(std::ceil(x1)) + 1, int(std::ceil(y1)) + 1)) & whole;
      if (box.empty()) continue;
      std::vector<std::pair<float, float>> local;
      collect(box, std::max(1, int(std::sqrt(double(box.area()) / 4000.0))), &local);
      if (local.size() < kMinGreySamples) continue;
      double gain, offset, rms;
      if (!GreyLine(local, &gain, &offset, &rms)) continue;  // a footprint of one grey: keep the map's line
      frame.out_scale = gain, frame.out_shift = offset;
      residuals.push_back(rms);
    }
    f.residual_grey_frames = Median(std::move(residuals));
    f.photometry = folded;
  }
  for (size_t m = 0; m < inputs.size(); ++m) {
    const FusedScan& f = result.scans[m];
    if (!f.registered) continue;
    MosaicLayer::Part part;
    part.scan = inputs[m].scan;
    part.photometry = f.photometry;
    for (const auto& pose : thinned[m].poses)
      part.poses.push_back(pose ? std::optional<Affine2>(f.to_first * *pose) : std::nullopt);
    result.parts.push_back(std::move(part));
  }
  return result;
}

MosaicLayer FusedLayer(const FuseResult& fused, MosaicBlend blend, const std::string& name, const std::string& label) {
  MosaicLayer layer;
  layer.name = name;
  layer.label = label;
  layer.blend = blend;
  layer.poses = fused.parts.front().poses;
  layer.photometry = fused.parts.front().photometry;
  layer.more.assign(fused.parts.begin() + 1, fused.parts.end());
  return layer;
}

}  // namespace combwatch
