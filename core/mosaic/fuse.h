// Several scans of one comb in one picture (`combwatch fuse`).
//
// The comb does not move between scans; the gantry's zero, scale and drift
// do, so each map is in its own world. FuseMaps registers every map to the
// first through their mosaics, not through odometry:
//  1. each scan's photometry (EstimatePhotometry under its map's poses) and
//     its bee-free layer rendered on its own canvas at one common reduced
//     scale (the largest at which every canvas has at most
//     FuseOptions::register_pixels pixels, at most 0.5);
//  2. the translation between a map's mosaic and the first's from phase
//     correlation (any offset the canvases' overlap allows), then the weighted
//     inverse-compositional affine KLT (3 levels, the covered pixels as the
//     weight) from there: to_first takes world px of that map to world px of
//     the first;
//  3. the grey-level line that takes the map's corrected levels to the
//     first's over the registered overlap (Huber IRLS), then one per frame
//     over its footprint (lighting differs between a scan's rows and across
//     a frame; the map's line where a footprint has too few samples), folded
//     into the map's photometry, so the scans composite without a step.
// A map that does not register (the KLT's criterion) is reported with the
// reason and left out of the fused layers; it is never drawn at a guess.
// The fused layers are the first scan's layer with the other scans as
// MosaicLayer::more, their poses to_first * pose.
#pragma once

#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/affine.h"
#include "core/mosaic/mosaic.h"
#include "core/mosaic/photometry.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

struct FuseInput {
  std::string name;  // the map folder, for messages
  std::shared_ptr<const Scan> scan;
  std::vector<std::optional<Affine2>> poses;  // the map's poses, parallel to scan->frames
};

struct FuseOptions {
  double register_pixels = 4e6;  // mosaic pixels per scan at the registration scale, at most
  // Views of a point in the fused layer: each of N scans is thinned
  // (ThinPoses) to max(4, composite_views / N); 0: every frame.
  int composite_views = kCompositeViews;
  PhotometryOptions photometry;
  int threads = 1;
  bool IsValid(std::string* error) const;
};

struct FusedScan {
  std::string name;
  bool registered = false;
  std::string failure;      // why not, empty when registered
  Affine2 to_first;         // world px of this map -> world px of the first (identity for the first)
  double register_scale = 0;          // mosaic px per world px of the registration
  double phase_shift_px[2] = {0, 0};  // the phase-correlation start, world px
  double phase_response = 0;          // its peak's share (0..1)
  int iterations = 0;
  double e_grad = 0;
  double predicted_error_px = 0;  // 2 sigma anywhere on the registered mosaic, world px
  double overlap_share = 0;       // share of this map's mosaic inside the first's
  double grey_gain = 1, grey_offset = 0;  // this map's corrected levels -> the first's
  bool grey_matched = true;  // false: too little shared grey to fit the line; drawn in its own levels
  double residual_grey = 0;       // robust RMS (1.4826 MAD) of the grey difference after the map's line, levels
  double residual_grey_frames = 0;  // the median over frames of the same after each frame's own line
  std::shared_ptr<const Photometry> photometry;  // with the grey line folded in
};

struct FuseResult {
  std::vector<FusedScan> scans;  // parallel to the inputs
  // The inputs as parts of one layer: [0] is the first scan, the rest are
  // the registered others with poses in the first's world (the frames
  // ThinPoses keeps; the others nullopt).
  std::vector<MosaicLayer::Part> parts;
};

// An error when fewer than two inputs are given, an option is invalid or the
// first map cannot be rendered; a later map that fails is a FusedScan with
// registered = false. Unreadable frames go to `issues` (may be null).
Result<FuseResult> FuseMaps(const std::vector<FuseInput>& inputs, const FuseOptions& options,
                            std::vector<ScanIssue>* issues = nullptr);

// The fused layer of `blend` (beefree, views, seamless, beefree-heat, ...):
// the first scan with the others as MosaicLayer::more.
MosaicLayer FusedLayer(const FuseResult& fused, MosaicBlend blend, const std::string& name, const std::string& label);

}  // namespace combwatch
