// Per-scan diagnostics: the numbers `combwatch diagnose` prints and the daemon
// exports after every scan (one code path for both).
//
// Rows come from odometry. Every frame is registered with its next
// `neighbours` frames in the same row (weighted KLT, odometry start). A pair
// counts as a success when it passes the KLT's criterion AND, where the row
// allows it, agrees with the other pairs of its triangles (i, i+1, i+2):
// T_i,i+2 must equal T_i,i+1 T_i+1,i+2 within consistency_px. Each piece of
// comb is seen in several frames while the bees move; a registration that
// locked onto moving bees in one pair does not compose with the others. A pair
// needs one closing triangle and no failing triangle that blames it: a
// failing triangle blames its pairs that no closing triangle vouches for, all
// three when each is vouched for (two pairs sharing a frame can share its bias
// and agree while both are wrong; the third pair exposes them). Triangle
// partners need only be aligned (KltResult::aligned). A pair that passes the
// criterion but has no triangle with aligned partners is not corroborated and
// does not count as a success (a wrong success would raise a false drift
// alarm; a missing one only lowers the sample). Rows too short for a triangle
// keep the criterion's verdict.
//
// The summary is computed over adjacent pairs (one gantry step each).
#pragma once

#include <array>
#include <atomic>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/affine.h"
#include "core/image/preprocess.h"
#include "core/registration/heatmap.h"
#include "core/registration/klt.h"
#include "core/registration/weights.h"
#include "core/result.h"
#include "core/scan/rows.h"
#include "core/scan/scan.h"
#include "core/enum_names.h"

namespace combwatch {

inline constexpr const char* kDiagnosticsFormat = "combwatch-diagnostics/1";

enum class HeatmapSource { kAuto, kScan, kOnnx, kNone };

inline constexpr EnumName<HeatmapSource> kHeatmapSourceNames[] = {
    {HeatmapSource::kAuto, "auto"}, {HeatmapSource::kScan, "scan"}, {HeatmapSource::kOnnx, "onnx"},
    {HeatmapSource::kNone, "none"}};
constexpr std::span<const EnumName<HeatmapSource>> EnumNames(HeatmapSource) { return kHeatmapSourceNames; }
inline const char* HeatmapSourceName(HeatmapSource v) { return NameOf(v); }
inline bool ParseHeatmapSource(const std::string& name, HeatmapSource* out) { return ParseEnum(name, out); }

struct DiagnoseOptions {
  int neighbours = 2;  // N_r: pairs (k, k+1 .. k+N_r) within a row; >= 2 enables the triangle check
  bool require_consistency = true;
  double consistency_px = 1.0;       // triangle closure tolerance, px, over the three-way overlap
  double visible_occlusion = 0.6;    // pairs at or below this occlusion form the health figure
  double row_change_fraction = 0.3;  // odometry y step (share of image height) that starts a new row
  HeatmapSource heatmaps = HeatmapSource::kAuto;  // auto: the scan's heatmaps/ if present, else none
  OnnxHeatmapOptions onnx;
  // Heatmaps always give the occlusion figure; as pixel weights they are off
  // by default because the KLT's model-free weighting did better on every
  // scan measured (bench/weighting_table.sh: sim small 100 % of pairs against
  // 90-95 % with distance-transform weights, dense 81-90 % against 71 %, all
  // without a wrong success). `weights.scheme = kDistance` is the thesis method.
  WeightOptions weights = {WeightScheme::kNone};
  PreprocessOptions preprocess;
  KltOptions klt;
  int threads = 0;  // 0: all cores

  bool IsValid(std::string* error) const;
};

enum class Consistency { kUnchecked, kCorroborated, kContradicted, kUncorroborated };
inline constexpr EnumName<Consistency> kConsistencyNames[] = {
    {Consistency::kUnchecked, "unchecked"}, {Consistency::kCorroborated, "corroborated"},
    {Consistency::kContradicted, "contradicted"}, {Consistency::kUncorroborated, "uncorroborated"}};
constexpr std::span<const EnumName<Consistency>> EnumNames(Consistency) { return kConsistencyNames; }
inline const char* ConsistencyName(Consistency v) { return NameOf(v); }
inline bool ParseConsistency(const std::string& name, Consistency* out) { return ParseEnum(name, out); }

struct PairDiagnosis {
  int i = 0, j = 0;       // frame indices (frames.csv index)
  int step = 1;           // j - i in row order (1 = adjacent)
  int row = 0;
  int direction = 1;      // +1 forward (gantry x increasing), -1 reverse
  std::string kind = "intra";
  KltResult klt;
  bool criterion = false;  // the KLT's own criterion
  bool success = false;    // criterion and consistency
  Consistency consistency = Consistency::kUnchecked;
  double occlusion = 0;    // share of the overlap covered by bees
  bool occlusion_from_heatmap = false;
  Affine2 T_odometry;      // the odometry prediction (the start)
  std::array<double, 2> correction_px{0, 0};  // t(T_ij) - (t_j - t_i)
  double affine_deviation = 0;
  AffineParts parts;
  double seconds = 0;      // registration time
};

struct Stats {
  double median = 0, mean = 0, std = 0, p95 = 0;
  size_t count = 0;
  static Stats Of(std::vector<double> values);
  // The figure, or NaN when no pair measured it (count 0): for the exporter,
  // the history and the report a gap, never the 0 of a perfect mount.
  double MedianOrNaN() const { return count > 0 ? median : std::numeric_limits<double>::quiet_NaN(); }
  double P95OrNaN() const { return count > 0 ? p95 : std::numeric_limits<double>::quiet_NaN(); }
};

struct DirectionSummary {
  size_t pairs = 0;
  double success_ratio = 0;
  std::array<double, 2> drift_px_per_step{0, 0};  // signed mean correction, x and y
};

struct RowSummary {
  int row = 0;
  int direction = 1;
  size_t frames = 0, pairs = 0;
  double success_ratio = 0;
  std::array<double, 2> mean_correction_px{0, 0};
};

struct ScanSummary {
  size_t frames = 0, positioned_frames = 0, rows = 0;
  size_t pairs = 0;           // adjacent pairs
  size_t pairs_total = 0;     // every registered pair (all steps)
  size_t successes = 0;
  double success_ratio = 0;
  size_t visible_pairs = 0;   // adjacent pairs with occlusion <= visible_occlusion
  double success_ratio_visible = 0;
  double criterion_ratio = 0;  // share passing the KLT criterion alone
  size_t contradicted = 0;     // pairs a triangle contradicted
  Stats correction_x, correction_y, correction_norm;  // px, successful adjacent pairs
  Stats affine_deviation, rotation_rad, scale_deviation, shear;
  double mean_occlusion = 0;
  DirectionSummary forward, reverse;
  std::vector<RowSummary> rows_detail;
  double pixel_size_um = 0;
  double seconds = 0;  // wall time of the diagnosis
};

struct Diagnosis {
  std::string scan_id, robot, side;
  std::string heatmap_source;  // what weighted the pairs: scan, onnx, none
  std::vector<PairDiagnosis> pairs;
  ScanSummary summary;
  std::vector<ScanIssue> issues;  // the scan's and the frames' (bad image, no position)
};

using DiagnoseProgress = std::function<void(size_t done, size_t total)>;

// Rows come from core/scan/rows.h (AssignRows), shared with the mapping job.

// Runs the whole diagnosis. Fails only on invalid options or an ONNX model that
// does not load; frame-level problems become issues.
Result<Diagnosis> DiagnoseScan(const Scan& scan, const DiagnoseOptions& options,
                               const DiagnoseProgress& progress = nullptr);

// Sets consistency and success of every pair from the triangles of its row
// (see the file comment). Exposed for tests and the mapping job.
void ApplyRowConsistency(const Scan& scan, const RowAssignment& rows, const DiagnoseOptions& options,
                         std::vector<PairDiagnosis>& pairs);

// Recomputes the summary from the pairs (used by DiagnoseScan and by tests).
ScanSummary Summarise(const Scan& scan, const RowAssignment& rows, const std::vector<PairDiagnosis>& pairs,
                      const DiagnoseOptions& options);

// diagnostics.json (combwatch-diagnostics/1) and its reader.
nlohmann::json ToJson(const Diagnosis& diagnosis);
Result<Diagnosis> DiagnosisFromJson(const nlohmann::json& json);
// Reads a diagnostics.json; errors name the file.
Result<Diagnosis> ReadDiagnosisFile(const std::filesystem::path& path);

// The short human summary `combwatch diagnose` prints.
std::string FormatSummary(const Diagnosis& diagnosis);

}  // namespace combwatch
