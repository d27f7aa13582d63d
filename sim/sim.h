// A synthetic comb, bees and gantry that exercise every path of the pipeline.
//
// SimScan renders frames on the fly, deterministically from SimOptions::seed,
// without touching disk (benchmarks) and WriteSimScan writes the scan format
// with heatmaps/ and truth.csv (tests, CI, demos).
//
// World frame: world pixels at the scan's pixel size, x right, y down, origin
// at the gantry's zero, which is the top-left pixel centre of frame 0 at its
// nominal position; the comb area is the scanned area grown by
// CombOptions::margin_mm on every side (its top-left is at -margin). The true
// pose of frame k takes its image pixels to world pixels (truth.csv):
//   true_pose(k) = [mm_to_px * true_position_mm(k)] + [c - A_k c] + A_k (u, v)
// with A_k the small true camera affine about the image centre c. The gantry
// reports positions in mm with the configured odometry errors;
// odometry.mm_to_px is the nominal diag(1000 / pixel_size_um).
//
// Serpentine: row r runs left to right when r is even, right to left when odd;
// frame k = r * cols + j is the j-th frame of row r. Within a row the gantry
// moves at constant speed and frames are taken on the move every
// frame_interval_s; a row change takes row_change_s. Times are seconds after
// the first frame on the CAN clock; frame timestamps (frames.csv) are on the
// camera clock, which runs clock_offset_ms ahead.
//
// Bees: BeeOptions::coverage is the total bee area (body, wings, legs) over the
// comb area; above 1 bees lie in layers. Spread evenly, the share of a frame
// they cover is about 1 - exp(-coverage); clusters cover some frames entirely.
// Heatmaps hold the bee confidence with the frame's geometry (shadows excluded).
//
// Rendering is a smooth function of the pose (every edge is at least ~1 px
// soft, textures are band-limited), so a frame rendered at a pose matches the
// neighbouring frame resampled with the true relative transform to well under
// a grey level. A 640x360 frame takes tens of ms, a 1920x1080 one ~0.2 s.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch::sim {

struct CombOptions {
  double cell_mm = 5.4;         // cell width across flats
  double wall_mm = 0.4;         // wall thickness
  double capped_fraction = 0.25;
  double honey_fraction = 0.25;
  double brood_fraction = 0.2;   // open brood (larvae); the rest is empty, some cells with eggs or pollen
  double margin_mm = 20;         // comb area extends this far past the scanned area; negative:
                                 // the scan overruns the comb and edge frames see the wooden frame
  double frame_bar_mm = 22;      // width of the wooden frame bars; past them the dark hive wall
  // Where the comb lies against this scan's gantry zero: the comb point that
  // a scan with offset 0 sees at world mm p is seen here at p + offset. Scans
  // of one comb (same comb seed) with different offsets are the robot's
  // repeated scans after the gantry re-homed.
  std::array<double, 2> offset_mm = {0, 0};
};

struct BeeOptions {
  double coverage = 0.3;          // expected share of comb covered by bees, 0..~1.5 (multi-layer)
  double cluster_fraction = 0.5;  // share of bees in dense clusters
  double body_length_mm = 13;
  double body_width_mm = 4.5;
  double speed_mm_per_s = 4;      // mean walking speed; some bees sit still
  double still_fraction = 0.3;
};

struct LightingOptions {
  double row_gain_sigma = 0.08;   // per-row multiplicative change
  double row_offset_sigma = 6;    // per-row additive change (8-bit levels)
  double gradient = 0.15;         // linear illumination gradient across a frame
  double vignetting = 0.25;       // darkening at the frame corners
  double noise_sigma = 2.0;       // sensor noise (8-bit levels)
  double blur_sigma_px = 0.6;     // optics
  double frame_gain_sigma = 0.01; // per-frame exposure flicker (multiplicative)
  // A dirty or fogged patch of the glass: frames taken with the gantry inside
  // [x0, y0, x1, y1] (mm, the positions' coordinates) are blurred by
  // dirty_blur_sigma_px on top of the optics and lose contrast to
  // dirty_contrast (a haze), so their pairs fail to register.
  std::optional<std::array<double, 4>> dirty_patch_mm;
  double dirty_blur_sigma_px = 8.0;
  double dirty_contrast = 0.2;
};

struct GantryOptions {
  int rows = 3;
  int cols = 8;
  int width = 640;                 // image width, px
  int height = 360;
  double pixel_size_um = 40.0;
  double overlap_x = 0.75;         // within a row
  double overlap_y = 0.2;          // between rows
  double frame_interval_s = 0.25;  // between frames within a row
  double row_change_s = 2.0;       // time to move to the next row
  double report_rate_hz = 50;      // CAN position reports
  int64_t start_time_ns = 1723716000000000000;
};

struct OdometryErrorOptions {
  double scale_error_x = 0.004;    // reported = true * (1 + e)
  double scale_error_y = -0.003;
  double backlash_mm = 0.08;       // x lag after a direction reversal
  double row_drift_mm = 0.05;      // random walk per row
  double noise_mm = 0.01;          // per report
  double jump_probability = 0.0;   // per frame: a sudden offset
  double jump_mm = 0.5;
  double clock_offset_ms = 3.0;    // camera clock minus CAN clock
  double squareness_rad = 0.0;     // axes not square: reported y = true y + squareness * true x
};

struct AffineTruthOptions {
  double rotation_rad = 0.0015;    // mean camera rotation (a tilted mount)
  double rotation_sigma_rad = 0.0003;
  double scale_sigma = 0.0003;
  double shear_sigma = 0.0003;
};

struct SimOptions {
  uint64_t seed = 1;                  // bees, lighting, noise, odometry errors, camera affine
  std::optional<uint64_t> comb_seed;  // the comb's cells and textures (default: seed)
  std::string scan_id = "sim-small";
  std::string robot = "sim";
  std::string side = "A";
  CombOptions comb;
  BeeOptions bees;
  LightingOptions lighting;
  GantryOptions gantry;
  OdometryErrorOptions odometry;
  AffineTruthOptions affine;
  bool write_heatmaps = true;
  bool sixteen_bit = false;

  // "small" (tests: seconds), "hive" (full-size 1920x1080 layout), "dense" (bee carpet).
  //   small: 3 x 8 frames of 640x360 at 40 um, bees cover ~0.3, the wooden frame
  //          shows at the scan's edges (margin -1.5 mm).
  //   dense: small with bee coverage 1.0, mostly in multi-layer clusters.
  //   hive:  20 rows x 450 cols = 9000 frames of 1920x1080 at 20 um
  //          (overlap 0.975 / 0.2: a ~470 x 370 mm comb), coverage 0.4, rare jumps.
  //   drift: the hive's serpentine at 6 x 30 frames of 640x360 with odometry
  //          drifting by tens of px (scale, squareness, row walk, jumps): the
  //          mapping job's accuracy test.
  static Result<SimOptions> Preset(const std::string& name);
  // False with a message naming the offending field ("gantry.overlap_x must be in (0, 1), got 1").
  bool IsValid(std::string* error) const;
};

class SimScan {
 public:
  explicit SimScan(const SimOptions& options);  // options must be valid
  ~SimScan();
  SimScan(const SimScan&) = delete;
  SimScan& operator=(const SimScan&) = delete;

  size_t frame_count() const;
  ScanMeta meta() const;
  int64_t frame_timestamp_ns(size_t k) const;  // on the camera clock
  Affine2 true_pose(size_t k) const;
  int row_of(size_t k) const;
  // What the gantry reports over CAN, time-ordered, covering every frame.
  const std::vector<PositionSample>& positions() const;
  // Thread-safe. Returns CV_8UC1 (or CV_16UC1 with sixteen_bit); heatmap, if
  // given, receives the bee confidence (CV_8UC1, 255 = bee).
  cv::Mat RenderFrame(size_t k, cv::Mat* heatmap = nullptr) const;
  // Whether frame k was taken inside the lighting's dirty patch (blurred).
  bool InDirtyPatch(size_t k) const;

  const SimOptions& options() const;
  int col_of(size_t k) const;  // column on the comb (0 = leftmost), not the order within the row
  double frame_time_s(size_t k) const;  // true capture time, seconds after frame 0, CAN clock
  // Where the gantry truly was at frame k's capture, mm (no odometry error).
  std::array<double, 2> true_position_mm(size_t k) const;
  // True gantry position at any time (seconds after frame 0, CAN clock), mm.
  std::array<double, 2> true_position_at(double time_s) const;
  // Thread-safe. The view of an arbitrary pose (image pixels to world pixels)
  // with bees as they are at time_s, the lighting of frame lighting_frame's row
  // and that frame's sensor noise. RenderFrame(k) is
  // RenderView(true_pose(k), frame_time_s(k), k, heatmap), blurred inside the
  // dirty patch. For registration
  // tests and benchmarks that need pairs with a chosen relative transform.
  cv::Mat RenderView(const Affine2& pose, double time_s, size_t lighting_frame, cv::Mat* heatmap = nullptr) const;
  // Number of simulated bees on the whole comb.
  size_t bee_count() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

using Progress = std::function<void(size_t done, size_t total)>;

// Writes the scan directory `out` (scan.json, frames.csv, frames/, positions.csv,
// heatmaps/, truth.csv) rendering on `threads` threads (<= 0: one per core);
// frames are written in index order and the output is byte-identical for any
// thread count. Invalid options are an error naming the field.
Status WriteSimScan(const SimOptions& options, const std::filesystem::path& out, int threads,
                    const Progress& progress = nullptr);

}  // namespace combwatch::sim
