// SimOptions presets and validation.
#include <cmath>
#include <sstream>

#include "sim/sim.h"

namespace combwatch::sim {
namespace {

// Collects the first problem; every check names its field.
class Checker {
 public:
  explicit Checker(std::string* error) : error_(error) {}
  bool ok() const { return ok_; }

  void Fail(const std::string& field, const std::string& rule, double value) {
    if (!ok_) return;
    ok_ = false;
    if (error_) {
      std::ostringstream s;
      s << field << " must be " << rule << ", got " << value;
      *error_ = s.str();
    }
  }
  void Fail(const std::string& message) {
    if (!ok_) return;
    ok_ = false;
    if (error_) *error_ = message;
  }
  // lo < v < hi, lo <= v <= hi, ... ; NaN fails every range.
  void Positive(const std::string& f, double v) {
    if (!(v > 0) || !std::isfinite(v)) Fail(f, "positive", v);
  }
  void NonNegative(const std::string& f, double v) {
    if (!(v >= 0) || !std::isfinite(v)) Fail(f, ">= 0", v);
  }
  void Closed(const std::string& f, double v, double lo, double hi) {
    if (!(v >= lo && v <= hi)) Fail(f, Range("[", lo, hi, "]"), v);
  }
  void Open(const std::string& f, double v, double lo, double hi) {
    if (!(v > lo && v < hi)) Fail(f, Range("(", lo, hi, ")"), v);
  }
  void Finite(const std::string& f, double v) {
    if (!std::isfinite(v)) Fail(f, "finite", v);
  }

 private:
  static std::string Range(const char* open, double lo, double hi, const char* close) {
    std::ostringstream s;
    s << "in " << open << lo << ", " << hi << close;
    return s.str();
  }
  std::string* error_;
  bool ok_ = true;
};

}  // namespace

Result<SimOptions> SimOptions::Preset(const std::string& name) {
  SimOptions o;
  if (name == "small") {
    o.scan_id = "sim-small";
    // The scan runs 1.5 mm past the comb, so edge frames show the wooden frame.
    o.comb.margin_mm = -1.5;
    return o;
  }
  if (name == "dense") {
    o.scan_id = "sim-dense";
    o.comb.margin_mm = -1.5;
    o.bees.coverage = 1.0;
    o.bees.cluster_fraction = 0.75;
    o.bees.still_fraction = 0.4;
    return o;
  }
  if (name == "hive") {
    o.scan_id = "sim-hive";
    GantryOptions& g = o.gantry;
    // 20 rows x 450 cols = 9000 frames of 38.4 x 21.6 mm; steps of 0.96 mm
    // along a row and 17.3 mm between rows cover a 470 x 370 mm comb.
    g.rows = 20;
    g.cols = 450;
    g.width = 1920;
    g.height = 1080;
    g.pixel_size_um = 20.0;
    g.overlap_x = 0.975;
    g.overlap_y = 0.2;
    g.frame_interval_s = 0.25;
    g.row_change_s = 2.5;
    o.comb.margin_mm = -3.0;
    o.bees.coverage = 0.4;
    o.bees.cluster_fraction = 0.4;
    OdometryErrorOptions& e = o.odometry;
    e.scale_error_x = 0.0025;
    e.scale_error_y = -0.0015;
    e.backlash_mm = 0.04;
    e.row_drift_mm = 0.03;
    e.noise_mm = 0.004;
    e.jump_probability = 0.0005;
    e.jump_mm = 0.3;
    e.clock_offset_ms = 3.0;
    e.squareness_rad = 0.0004;
    return o;
  }
  if (name == "drift") {
    // The hive's serpentine with odometry that drifts by tens of px, at a
    // size that maps in seconds: 6 rows x 30 cols of 640x360 at 40 um.
    o.scan_id = "sim-drift";
    o.gantry.rows = 6;
    o.gantry.cols = 30;
    o.comb.margin_mm = 5.0;
    OdometryErrorOptions& e = o.odometry;
    e.scale_error_x = 0.008;    // 37 px short at the end of a 4640 px row
    e.scale_error_y = -0.004;
    e.backlash_mm = 0.08;
    e.row_drift_mm = 0.15;      // a 3.75 px random walk per row
    e.noise_mm = 0.01;
    e.jump_probability = 0.01;  // about two 7.5 px jumps per scan
    e.jump_mm = 0.3;
    e.squareness_rad = 0.002;   // 9 px of y across a row
    return o;
  }
  return Error{"unknown simulator preset '" + name + "' (known: small, dense, hive, drift)"};
}

bool SimOptions::IsValid(std::string* error) const {
  Checker c(error);
  if (scan_id.empty()) c.Fail("scan_id must not be empty");

  c.Positive("comb.cell_mm", comb.cell_mm);
  if (!std::isfinite(comb.offset_mm[0]) || !std::isfinite(comb.offset_mm[1])) c.Fail("comb.offset_mm must be finite");
  c.Open("comb.wall_mm", comb.wall_mm, 0, 0.5 * comb.cell_mm);
  c.Closed("comb.capped_fraction", comb.capped_fraction, 0, 1);
  c.Closed("comb.honey_fraction", comb.honey_fraction, 0, 1);
  c.Closed("comb.brood_fraction", comb.brood_fraction, 0, 1);
  if (c.ok() && comb.capped_fraction + comb.honey_fraction + comb.brood_fraction > 1 + 1e-9) {
    c.Fail("comb.capped_fraction + comb.honey_fraction + comb.brood_fraction", "<= 1",
           comb.capped_fraction + comb.honey_fraction + comb.brood_fraction);
  }
  c.Finite("comb.margin_mm", comb.margin_mm);
  c.NonNegative("comb.frame_bar_mm", comb.frame_bar_mm);

  c.Closed("bees.coverage", bees.coverage, 0, 3);
  c.Closed("bees.cluster_fraction", bees.cluster_fraction, 0, 1);
  c.Positive("bees.body_length_mm", bees.body_length_mm);
  c.Positive("bees.body_width_mm", bees.body_width_mm);
  if (c.ok() && bees.body_width_mm > bees.body_length_mm) {
    c.Fail("bees.body_width_mm", "<= bees.body_length_mm", bees.body_width_mm);
  }
  c.NonNegative("bees.speed_mm_per_s", bees.speed_mm_per_s);
  c.Closed("bees.still_fraction", bees.still_fraction, 0, 1);

  c.NonNegative("lighting.row_gain_sigma", lighting.row_gain_sigma);
  c.NonNegative("lighting.row_offset_sigma", lighting.row_offset_sigma);
  c.Closed("lighting.gradient", lighting.gradient, 0, 1);
  c.Closed("lighting.vignetting", lighting.vignetting, 0, 0.9);
  c.NonNegative("lighting.noise_sigma", lighting.noise_sigma);
  c.Closed("lighting.blur_sigma_px", lighting.blur_sigma_px, 0, 10);
  c.Closed("lighting.frame_gain_sigma", lighting.frame_gain_sigma, 0, 0.5);
  c.Closed("lighting.dirty_blur_sigma_px", lighting.dirty_blur_sigma_px, 0.1, 50);
  c.Closed("lighting.dirty_contrast", lighting.dirty_contrast, 0.01, 1);

  c.Closed("gantry.rows", gantry.rows, 1, 100000);
  c.Closed("gantry.cols", gantry.cols, 1, 100000);
  if (c.ok() && static_cast<double>(gantry.rows) * gantry.cols > 1e6) {
    c.Fail("gantry.rows * gantry.cols", "<= 1000000", static_cast<double>(gantry.rows) * gantry.cols);
  }
  c.Closed("gantry.width", gantry.width, 16, 16384);
  c.Closed("gantry.height", gantry.height, 16, 16384);
  c.Positive("gantry.pixel_size_um", gantry.pixel_size_um);
  c.Open("gantry.overlap_x", gantry.overlap_x, 0, 1);
  c.Open("gantry.overlap_y", gantry.overlap_y, 0, 1);
  c.Positive("gantry.frame_interval_s", gantry.frame_interval_s);
  c.Positive("gantry.row_change_s", gantry.row_change_s);
  c.Closed("gantry.report_rate_hz", gantry.report_rate_hz, 0.1, 100000);
  if (c.ok() && gantry.start_time_ns < 0) c.Fail("gantry.start_time_ns", ">= 0", static_cast<double>(gantry.start_time_ns));

  c.Open("odometry.scale_error_x", odometry.scale_error_x, -0.5, 0.5);
  c.Open("odometry.scale_error_y", odometry.scale_error_y, -0.5, 0.5);
  c.NonNegative("odometry.backlash_mm", odometry.backlash_mm);
  c.NonNegative("odometry.row_drift_mm", odometry.row_drift_mm);
  c.NonNegative("odometry.noise_mm", odometry.noise_mm);
  c.Closed("odometry.jump_probability", odometry.jump_probability, 0, 1);
  c.NonNegative("odometry.jump_mm", odometry.jump_mm);
  c.Closed("odometry.clock_offset_ms", odometry.clock_offset_ms, -1000, 1000);
  c.Closed("odometry.squareness_rad", odometry.squareness_rad, -0.1, 0.1);

  c.Closed("affine.rotation_rad", affine.rotation_rad, -0.2, 0.2);
  c.Closed("affine.rotation_sigma_rad", affine.rotation_sigma_rad, 0, 0.05);
  c.Closed("affine.scale_sigma", affine.scale_sigma, 0, 0.05);
  c.Closed("affine.shear_sigma", affine.shear_sigma, 0, 0.05);

  if (c.ok()) {
    // The comb must not vanish: the scan may overrun it by less than half its size.
    const double px_mm = gantry.pixel_size_um / 1000.0;
    const double scan_w = (gantry.cols - 1) * gantry.width * (1 - gantry.overlap_x) * px_mm + gantry.width * px_mm;
    const double scan_h = (gantry.rows - 1) * gantry.height * (1 - gantry.overlap_y) * px_mm + gantry.height * px_mm;
    if (comb.margin_mm <= -0.25 * std::min(scan_w, scan_h)) {
      c.Fail("comb.margin_mm", "> -" + std::to_string(0.25 * std::min(scan_w, scan_h)) + " (a quarter of the scan)",
             comb.margin_mm);
    }
  }
  return c.ok();
}

}  // namespace combwatch::sim
