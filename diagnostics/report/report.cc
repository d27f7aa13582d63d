#include "diagnostics/report/report.h"

#include <cmath>

#include <Eigen/Dense>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/io/atomic_file.h"
#include "core/io/html.h"
#include "core/scan/rows.h"
#include "diagnostics/report/report_page.h"

namespace combwatch {
namespace fs = std::filesystem;

namespace {

// NaN and infinities are not JSON: they become null, which the page shows as "–".
nlohmann::json Number(double v) { return std::isfinite(v) ? nlohmann::json(v) : nlohmann::json(nullptr); }

nlohmann::json AxisJson(const AxisDrift& f) {
  return {{"scale_error", Number(f.scale_error)}, {"scale_error_sd", Number(f.scale_error_sd)},
          {"forward", Number(f.forward)},         {"reverse", Number(f.reverse)},
          {"residual_rms_px", Number(f.residual_rms_px)}, {"pairs", f.pairs}};
}

// The frame footprints: the map's poses where given, else odometry (A = I,
// t = mm_to_px * position). Unplaced frames are null.
nlohmann::json Frames(const ReportInputs& in, std::string* source) {
  const Scan& scan = *in.scan;
  nlohmann::json frames = nlohmann::json::array();
  const bool use_map = !in.map_poses.empty();
  *source = use_map ? (in.map_label.empty() ? std::string("map") : in.map_label) : "odometry";
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const int index = scan.frames[k].index;
    std::optional<Affine2> pose;
    if (use_map) {
      if (index >= 0 && size_t(index) < in.map_poses.size()) pose = in.map_poses[size_t(index)];
    } else if (const auto t = scan.OdometryPx(k)) {
      pose = Affine2::Translation((*t)[0], (*t)[1]);
    }
    const double t_s = double(scan.frames[k].timestamp_ns - scan.frames.front().timestamp_ns) * 1e-9;
    nlohmann::json f = {{"index", index}, {"t_s", t_s}};
    f["pose"] = pose ? nlohmann::json(pose->ToArray()) : nlohmann::json(nullptr);
    frames.push_back(std::move(f));
  }
  return frames;
}

// The scan rules evaluated on this scan alone, as the daemon would at its end.
HealthReport ScanVerdict(const ReportInputs& in) {
  HealthInputs h;
  const int64_t end_ns = in.scan->frames.empty() ? 0 : in.scan->frames.back().timestamp_ns;
  h.now_ns = end_ns;
  h.started_ns = end_ns;
  h.last_scan = in.diagnosis->summary;
  h.last_scan_completed_ns = end_ns;
  h.camera.up = h.positions.up = true;
  return EvaluateHealth(h, in.thresholds);
}

// The rules that judge a scan (the others are about the daemon's drivers,
// disk and queue, which a report of one scan cannot know).
bool IsScanRule(HealthRule r) {
  switch (r) {
    case HealthRule::kRegistrationSuccess:
    case HealthRule::kOdometryDrift:
    case HealthRule::kOdometryCorrection:
    case HealthRule::kMountAffine:
    case HealthRule::kScanPairs:
      return true;
    default:
      return false;
  }
}

nlohmann::json Health(const ReportInputs& in) {
  const HealthReport verdict = ScanVerdict(in);
  nlohmann::json rules = nlohmann::json::array();
  const std::vector<RuleLevel> levels = RuleLevels(in.thresholds);
  for (const RuleVerdict& r : verdict.rules) {
    if (!IsScanRule(r.rule)) continue;
    nlohmann::json lv = nlohmann::json::array();
    for (const RuleLevel& l : levels) {
      if (l.rule == r.rule) lv.push_back({{"level", ComponentStatusName(l.level)}, {"value", l.value}, {"key", std::string("health.") + l.field}});
    }
    rules.push_back({{"rule", HealthRuleName(r.rule)},
                     {"component", ComponentName(RuleComponent(r.rule))},
                     {"status", ComponentStatusName(r.status)},
                     {"value", Number(r.value)},
                     {"reason", r.reason},
                     {"levels", lv}});
  }
  nlohmann::json h = {{"rules", rules}};
  if (in.recorded_health) {
    h["source"] = "history";
    h["recorded"] = *in.recorded_health;
  } else {
    h["source"] = "scan";
  }
  return h;
}

// What the page draws of diagnostics.json: the summary and the adjacent
// intra-row pairs with the fields it shows (a 9000-frame scan's full file is
// several MB more; the page links it). Values are diagnostics.json's own.
nlohmann::json PageDiagnosis(const Diagnosis& d) {
  nlohmann::json full = ToJson(d);
  nlohmann::json pairs = nlohmann::json::array();
  static const char* kFields[] = {"i", "j", "row", "step", "kind", "direction", "success", "failure", "correction_px",
                                  "e_grad", "rotation_rad", "scale_deviation", "shear", "occlusion"};
  for (const auto& p : full["pairs"]) {
    if (p.value("kind", "") != "intra" || p.value("step", 0) != 1) continue;
    nlohmann::json q;
    for (const char* f : kFields)
      if (p.contains(f)) q[f] = p[f];
    pairs.push_back(std::move(q));
  }
  return {{"scan_id", full["scan_id"]}, {"heatmaps", full["heatmaps"]}, {"summary", full["summary"]}, {"pairs", pairs}};
}

nlohmann::json Trend(const ReportInputs& in) {
  nlohmann::json t = nlohmann::json::array();
  for (const TrendPoint& p : in.trend) {
    t.push_back({{"scan_id", p.scan_id},
                 {"end_s", double(p.end_ns) * 1e-9},
                 {"success_ratio", Number(p.success_ratio)},
                 {"correction_median_px", Number(p.correction_median_px)},
                 {"drift_forward_px", {Number(p.drift_forward_px[0]), Number(p.drift_forward_px[1])}},
                 {"drift_reverse_px", {Number(p.drift_reverse_px[0]), Number(p.drift_reverse_px[1])}},
                 {"affine_deviation_median", Number(p.affine_deviation_median)},
                 {"worst_health", p.worst_health},
                 {"this", p.scan_id == in.diagnosis->scan_id}});
  }
  return t;
}

}  // namespace

TrendPoint TrendPointOf(const std::string& scan_id, int64_t end_ns, const ScanSummary& s,
                        const std::string& worst_health) {
  TrendPoint p;
  p.scan_id = scan_id;
  p.end_ns = end_ns;
  p.success_ratio = s.visible_pairs > 0 ? s.success_ratio_visible : s.success_ratio;
  // A figure no pair measured is a gap in the trend (null), not a 0.
  p.correction_median_px = s.correction_norm.MedianOrNaN();
  p.drift_forward_px = s.forward.drift_px_per_step;
  p.drift_reverse_px = s.reverse.drift_px_per_step;
  p.affine_deviation_median = s.affine_deviation.MedianOrNaN();
  p.worst_health = worst_health;
  return p;
}

std::array<AxisDrift, 2> FitDrift(const Diagnosis& diagnosis, const std::array<double, 2>& min_step_rms_px) {
  std::array<AxisDrift, 2> fits;
  for (int axis = 0; axis < 2; ++axis) {
    // Least squares through 0 of c = slope * step; the visual step is then
    // (1 + slope) * step and scale_error = 1 / (1 + slope) - 1.
    struct Sums {
      double cd = 0, dd = 0, cc = 0;
      size_t n = 0;
    } all, fwd, rev;
    for (const PairDiagnosis& p : diagnosis.pairs) {
      if (p.kind != "intra" || p.step != 1 || !p.success) continue;
      const double d = axis == 0 ? p.T_odometry.tx : p.T_odometry.ty, c = p.correction_px[size_t(axis)];
      for (Sums* s : {&all, p.direction > 0 ? &fwd : &rev}) {
        s->cd += c * d;
        s->dd += d * d;
        s->cc += c * c;
        ++s->n;
      }
    }
    AxisDrift& f = fits[size_t(axis)];
    f.pairs = all.n;
    auto scale_of = [](const Sums& s) { return s.n > 0 && s.dd > 0 ? 1.0 / (1.0 + s.cd / s.dd) - 1.0 : std::nan(""); };
    if (all.n < 3 || !(all.dd > 0)) continue;
    const double slope = all.cd / all.dd;
    const double rss = std::max(0.0, all.cc - slope * all.cd);
    const double slope_sd = std::sqrt(rss / double(all.n - 1) / all.dd);
    f.residual_rms_px = std::sqrt(rss / double(all.n));
    // Told only along a travelled axis, and known to 1 % or better.
    const double step_rms = std::sqrt(all.dd / double(all.n));
    if (!(step_rms >= min_step_rms_px[size_t(axis)]) || !(slope_sd < 0.01) || !(std::abs(1.0 + slope) > 0.5)) continue;
    f.scale_error = scale_of(all);
    f.scale_error_sd = slope_sd / ((1.0 + slope) * (1.0 + slope));
    f.forward = scale_of(fwd);
    f.reverse = scale_of(rev);
  }
  return fits;
}

BacklashFit FitBacklash(const Scan& scan, const std::vector<std::optional<Affine2>>& map_poses,
                        double row_change_fraction) {
  BacklashFit f;
  if (map_poses.empty()) return f;
  const RowAssignment rows = AssignRows(scan, row_change_fraction);
  std::vector<std::array<double, 4>> samples;  // 1, x, reverse, d
  bool saw_fwd = false, saw_rev = false;
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const int index = scan.frames[k].index, row = rows.row_of[k];
    if (row < 0 || index < 0 || size_t(index) >= map_poses.size() || !map_poses[size_t(index)]) continue;
    const auto odometry = scan.OdometryPx(k);
    if (!odometry) continue;
    const double x = (*odometry)[0];
    const bool reverse = rows.row_direction[size_t(row)] < 0;
    (reverse ? saw_rev : saw_fwd) = true;
    samples.push_back({1.0, x, reverse ? 1.0 : 0.0, map_poses[size_t(index)]->tx - x});
  }
  f.frames = samples.size();
  if (!saw_fwd || !saw_rev || samples.size() < 6) return f;
  Eigen::MatrixXd A(samples.size(), 3);
  Eigen::VectorXd b(samples.size());
  for (size_t r = 0; r < samples.size(); ++r) {
    for (int c = 0; c < 3; ++c) A(Eigen::Index(r), c) = samples[r][size_t(c)];
    b(Eigen::Index(r)) = samples[r][3];
  }
  const Eigen::Matrix3d N = A.transpose() * A;
  Eigen::FullPivLU<Eigen::Matrix3d> lu(N);
  if (lu.rank() < 3) return f;
  const Eigen::Vector3d x = lu.solve(A.transpose() * b);
  const double s2 = (b - A * x).squaredNorm() / double(samples.size() - 3);
  const Eigen::Matrix3d cov = s2 * N.inverse();
  f.measured = true;
  f.backlash_px = x(2);
  f.backlash_sd_px = std::sqrt(std::max(0.0, cov(2, 2)));
  return f;
}

constexpr const char* kPreviewFile = "mosaic-preview.jpg";  // beside index.html
// The comb canvas is 1100 px wide: a preview of twice that stays sharp on a
// HiDPI screen and weighs a few hundred KB, where the map's 4096 px PNG is MBs.
constexpr int kPreviewMaxPx = 2200;
constexpr int kPreviewJpegQuality = 85;

// The map's preview as the report's JPEG, shrunk to kPreviewMaxPx wide when
// larger (area averaging), and its placement for the shrunk pixels.
Result<MosaicPreview> WritePreview(const MosaicPreview& preview, const fs::path& out) {
  const cv::Mat image = cv::imread(preview.png.string(), cv::IMREAD_GRAYSCALE);
  if (image.empty()) return Error{preview.png.string() + ": cannot read the mosaic preview"};
  MosaicPreview placed = preview;
  cv::Mat shown = image;
  if (image.cols > kPreviewMaxPx) {
    const int w = kPreviewMaxPx, h = std::max(1, int(std::lround(double(image.rows) * w / image.cols)));
    cv::resize(image, shown, cv::Size(w, h), 0, 0, cv::INTER_AREA);
  }
  // The preview's own pixels may not be preview.json's (an edited file):
  // place by the image, scaled from the declared size.
  const double fx = double(preview.width) / shown.cols, fy = double(preview.height) / shown.rows;
  placed.width = shown.cols;
  placed.height = shown.rows;
  placed.origin = {preview.origin[0] + (0.5 * fx - 0.5) * preview.pixel_size[0],
                   preview.origin[1] + (0.5 * fy - 0.5) * preview.pixel_size[1]};
  placed.pixel_size = {fx * preview.pixel_size[0], fy * preview.pixel_size[1]};
  std::vector<uchar> jpeg;
  if (!cv::imencode(".jpg", shown, jpeg, {cv::IMWRITE_JPEG_QUALITY, kPreviewJpegQuality}))
    return Error{"cannot encode the mosaic preview"};
  if (Status st = WriteFileAtomically(out, std::string(jpeg.begin(), jpeg.end())); !st) return st.error();
  placed.png = out;
  return placed;
}

nlohmann::json ReportData(const ReportInputs& in) {
  const Scan& scan = *in.scan;
  std::string pose_source;
  nlohmann::json data;
  data["format"] = "combwatch-report/1";
  data["scan"] = {{"scan_id", scan.meta.scan_id},
                  {"robot", scan.meta.robot},
                  {"side", scan.meta.side},
                  {"width", scan.meta.width},
                  {"height", scan.meta.height},
                  {"pixel_size_um", scan.meta.pixel_size_um}};
  data["frames"] = Frames(in, &pose_source);
  data["pose_source"] = pose_source;
  data["diagnostics"] = PageDiagnosis(*in.diagnosis);
  const auto fits = FitDrift(*in.diagnosis, {0.05 * scan.meta.width, 0.05 * scan.meta.height});
  const BacklashFit backlash = FitBacklash(scan, in.map_poses, in.row_change_fraction);
  data["drift_fit"] = {
      {"scale_model", "reported step = (1 + scale_error) x visual step: correction = -scale_error / (1 + scale_error) x "
                      "odometry step, least squares over the accepted adjacent pairs"},
      {"backlash_model", "per frame, map minus odometry along x = offset + slope x odometry x + backlash x [reverse row], "
                         "least squares over the frames the map placed"},
      {"x", AxisJson(fits[0])},
      {"y", AxisJson(fits[1])},
      {"backlash", {{"measured", backlash.measured}, {"backlash_px", Number(backlash.backlash_px)},
                    {"backlash_sd_px", Number(backlash.backlash_sd_px)}, {"frames", backlash.frames}}}};
  data["health"] = Health(in);
  data["max_e_grad"] = DiagnoseOptions{}.klt.max_e_grad;
  data["trend"] = Trend(in);
  data["links"] = {{"diagnostics", in.diagnostics_href}, {"mosaic", in.mosaic_href}, {"fused", in.fused_href}};
  if (in.preview) {
    const MosaicPreview& p = *in.preview;
    data["preview"] = {{"href", kPreviewFile}, {"layer", p.layer}, {"width", p.width}, {"height", p.height},
                       {"origin", p.origin}, {"pixel_size", p.pixel_size}};
  }
  return data;
}

Status WriteReport(const ReportInputs& in, const fs::path& out_dir, const fs::path& plots_dir,
                   std::vector<std::string>* warnings) {
  if (!in.scan || !in.diagnosis) return Error{"report: a scan and its diagnosis are needed"};
  std::error_code ec;
  fs::create_directories(out_dir / "uplot", ec);
  if (ec) return Error{"cannot create " + (out_dir / "uplot").string() + ": " + ec.message()};
  for (const char* name : {"uPlot.iife.min.js", "uPlot.min.css", "LICENSE.txt"}) {
    if (Status st = CopyFileAtomically(plots_dir / name, out_dir / "uplot" / name); !st)
      return Error{st.error().message + " (the uPlot build of the combwatch_web target)"};
  }
  ReportInputs drawn = in;
  drawn.preview.reset();
  if (in.preview) {
    if (auto placed = WritePreview(*in.preview, out_dir / kPreviewFile); placed.ok()) {
      drawn.preview = *placed;
    } else if (warnings) {
      warnings->push_back("the comb is drawn without the mosaic: " + placed.error().message);
    }
  }
  if (!drawn.preview) fs::remove(out_dir / kPreviewFile, ec);  // not one of an earlier report
  const std::string title = "combwatch report: " + in.scan->meta.scan_id;
  return WriteFileAtomically(out_dir / "index.html",
                             ReportPageHtml(EscapeHtml(title), ScriptSafeJson(ReportData(drawn))));
}

}  // namespace combwatch
