// The operator's report of one scan: a single offline page (index.html) that
// draws the measurements on the comb and beside it the numbers, written by
// `combwatch report` (docs/report.md).
//
// Everything the page shows is in one JSON document embedded in the page
// (ReportData), built here from the scan, its diagnosis and optionally its
// map and the history's trend; the page's script only draws it. The plots
// use uPlot, copied beside the page so that nothing is requested from
// outside the folder.
#pragma once

#include <array>
#include <filesystem>
#include <limits>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/affine.h"
#include "core/mosaic/mosaic.h"
#include "core/result.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/health/health.h"

namespace combwatch {

// One scan of the trend (the history's rows of this robot and side).
struct TrendPoint {
  std::string scan_id;
  int64_t end_ns = 0;
  double success_ratio = 0;         // the health figure (visible pairs when there are any)
  double correction_median_px = 0;
  std::array<double, 2> drift_forward_px{0, 0}, drift_reverse_px{0, 0};  // per step, x and y
  double affine_deviation_median = 0;
  std::string worst_health;         // as recorded by the daemon ("" when not recorded)
};

// A scan's point of the trend from its summary (the history's row).
TrendPoint TrendPointOf(const std::string& scan_id, int64_t end_ns, const ScanSummary& summary,
                        const std::string& worst_health);

// The gantry's odometry errors, as far as one scan shows them (docs/report.md).
//
// Scale: the reported step is (1 + scale_error) times the visual one, so an
// adjacent intra-row pair's correction is c = -scale_error / (1 + scale_error)
// * step, fitted by least squares through 0 over the accepted adjacent pairs
// of each axis, both directions together and each alone. It is told only
// along an axis the rows travel: where the steps' rms is below
// min_step_rms_px (the report uses 5 % of the image size along the axis; a
// row's y step is odometry noise around 0, which the visual step corrects
// whole) or the fit is not known to 1 %, it is undetermined (NaN).
struct AxisDrift {
  double scale_error = std::numeric_limits<double>::quiet_NaN();
  double scale_error_sd = std::numeric_limits<double>::quiet_NaN();
  double forward = std::numeric_limits<double>::quiet_NaN(), reverse = std::numeric_limits<double>::quiet_NaN();
  double residual_rms_px = std::numeric_limits<double>::quiet_NaN();
  size_t pairs = 0;
};
std::array<AxisDrift, 2> FitDrift(const Diagnosis& diagnosis, const std::array<double, 2>& min_step_rms_px);  // x, y

// Backlash cancels within a row (the direction does not change) and shows
// only between rows of opposite direction: with a map, each frame's
// odometry error d = t_map - t_odometry along x is fitted as
// d = offset + slope * x_odometry + backlash * [reverse row], least squares;
// backlash is the reverse rows' shift, px. Not measured without a map.
struct BacklashFit {
  bool measured = false;
  double backlash_px = std::numeric_limits<double>::quiet_NaN();
  double backlash_sd_px = std::numeric_limits<double>::quiet_NaN();
  size_t frames = 0;
};
BacklashFit FitBacklash(const Scan& scan, const std::vector<std::optional<Affine2>>& map_poses,
                        double row_change_fraction);

struct ReportInputs {
  const Scan* scan = nullptr;             // required
  const Diagnosis* diagnosis = nullptr;   // required
  std::vector<std::optional<Affine2>> map_poses;  // by frame index, empty: odometry footprints
  std::string map_label;                  // where the poses came from ("map poses.csv")
  double row_change_fraction = 0.3;       // the rows' rule (DiagnoseOptions), for the backlash fit
  std::vector<TrendPoint> trend;          // oldest first; may hold this scan
  // The verdict: the daemon's, as recorded in the history, when there is
  // one; else the scan rules evaluated here with `thresholds`.
  std::optional<std::string> recorded_health;  // ScanRecord::health
  HealthThresholds thresholds;
  std::string diagnostics_href = "diagnostics.json";  // links on the page
  std::string mosaic_href;                // "" when there is no mosaic
  std::string fused_href;                 // the fused map of the robot's side; "" when there is none
  // The map's mosaic preview, drawn under the footprints (beside the page as
  // mosaic-preview.jpg, at most 2200 px wide); nullopt: footprints on white.
  std::optional<MosaicPreview> preview;
};

// The JSON the page draws (its schema: docs/report.md).
nlohmann::json ReportData(const ReportInputs& inputs);

// Writes out_dir/index.html with the data embedded (and the preview as
// out_dir/mosaic-preview.jpg when there is one), and copies uPlot's
// uPlot.iife.min.js, uPlot.min.css and LICENSE.txt from plots_dir into
// out_dir/uplot/. Existing files of those names are replaced; nothing else
// in out_dir is touched. A preview that cannot be read or written leaves the
// page without it, with a line in `warnings` (when given), not an error.
Status WriteReport(const ReportInputs& inputs, const std::filesystem::path& out_dir,
                   const std::filesystem::path& plots_dir, std::vector<std::string>* warnings = nullptr);

}  // namespace combwatch
