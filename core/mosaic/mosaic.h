// Deep Zoom mosaic of a scan under one or more pose sets (libvips dzsave).
//
// Poses: T_i maps pixels of frame i to world pixels (SCAN_FORMAT.md; T_ij =
// T_i^-1 T_j). All layers share one canvas: the bounding box of every layer's
// warped frames at `scale` output pixels per world pixel, so one output pixel
// is the same world position in every layer and the page can switch between
// them without moving the view (MosaicReport::origin_x/y give the world pixel
// of output pixel (0, 0)'s centre). In each layer later frames are drawn on
// top of earlier ones (capture order = the order of scan.frames); uncovered
// canvas is `background`. A layer is written as `<layer.name>.dzi` +
// `<layer.name>_files/` (8-bit grey; 16-bit frames are shown as value / 257).
// The first layer also gives `preview.png` (at most preview_max_px wide) and
// its placement, `preview.json`: {"format": "combwatch-preview/1", "layer",
// "width", "height", "origin": world px of the centre of preview pixel (0, 0),
// "pixel_size": [world px per preview pixel in x, in y]}, so preview pixel
// (i, j) is at world (origin + (i, j) * pixel_size), as the scan report draws
// it under the footprints.
// With write_page, `index.html` and a copy of the OpenSeadragon build in
// `viewer_dir` (as `openseadragon/`) make out_dir a self-contained viewer of
// all layers, switchable; it loads over HTTP (`combwatch serve DIR`).
//
// Memory is bounded by the band, not the scan: each layer is rendered
// band_height_px output rows at a time; for each band the frames that reach
// it are loaded (LoadFrameImage), warped (OpenCV, bilinear) and released, a
// few at a time (`threads` decode in parallel), and the band is appended to a
// temporary raw file in out_dir that libvips then tiles. A frame that spans
// two bands is loaded twice. Disk: one output pixel per byte for the
// temporary file of the layer being written, removed afterwards.
//
// Frames without a pose (nullopt) are left out silently: the caller decided.
// Frames that cannot be read, and poses that are singular, become issues and
// are left out. An error (nothing written but what was complete) when an
// option is invalid, the canvas would exceed the size limits (a runaway pose)
// or writing fails. Existing `<name>.dzi` / `<name>_files/` / preview.* /
// index.html in out_dir are replaced only once the new one is complete.
// Thread-safe: libvips is initialised once per process.
#pragma once

#include <array>
#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/affine.h"
#include "core/enum_names.h"
#include "core/mosaic/photometry.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

struct MosaicOptions {
  double scale = 1.0;           // output px per frame px, (0, 1]
  int tile_size = 254;          // Deep Zoom tile size
  int tile_overlap = 1;
  int tile_quality = 85;        // JPEG quality of the tiles, 1..100
  int preview_max_px = 4096;    // preview.png width limit
  int band_height_px = 2048;    // rows of the output rendered at once
  int background = 0;           // grey level of canvas no frame covers, 0..255
  int threads = 1;              // frames decoded in parallel within a band
  double feather_share = 0.08;  // seamless: fade-in width over the frame's shorter side, (0, 0.5]
  // beefree / views: the reservoir of a band at most this (12 bytes per
  // output pixel: 1190 rows of the 23472 px wide hive mosaic)
  int64_t composite_band_bytes = 320ll << 20;
  int64_t max_canvas_side_px = 1'000'000;      // larger means a runaway pose, not a comb
  int64_t max_canvas_pixels = 16'000'000'000;  // bytes of the temporary file of one layer
  bool write_page = true;                      // index.html + openseadragon/ (needs viewer_dir)
  std::filesystem::path viewer_dir;            // OpenSeadragon build: openseadragon.min.js, images/
  bool IsValid(std::string* error) const;
};

// How the frames that cover an output pixel make it.
//   plain:    the last frame in capture order, raw grey levels (every pixel
//             one camera pixel; seams and bees as the camera saw them).
//   seamless: photometrically corrected frames (`photometry`), later on top
//             with a feathered edge: a frame fades in over
//             MosaicOptions::feather_share of its shorter side, so a seam is
//             a smooth transition and not a step. Geometry is the plain
//             layer's; no pixel moves.
//   beefree:  corrected frames; per output pixel a reservoir of up to
//             kBeeFreeSlots views, drawn uniformly (deterministically) among
//             the views that show comb: views whose heatmap says bee (heat >
//             0.2) enter only where no view shows comb. The pixel is the
//             median of the reservoir: a bee that moves, seen in fewer than
//             half the kept views, is gone; without heatmaps this median is
//             the whole test.
//   views:    per output pixel, the number of views that showed comb (heat
//             <= 0.2, or every view without heatmaps), 32 grey levels a view
//             (8 or more: white). 0 under a covered pixel means every view
//             saw a bee there: the bee-free layer shows a bee.
//   plain-heat / beefree-heat: the heatmap value carried by the view each
//             layer chose (0 without heatmaps): how much bee a layer shows,
//             as the detector (or the simulator's truth) sees it.
enum class MosaicBlend { kPlain, kSeamless, kBeeFree, kViews, kPlainHeat, kBeeFreeHeat };
inline constexpr EnumName<MosaicBlend> kMosaicBlendNames[] = {
    {MosaicBlend::kPlain, "plain"},          {MosaicBlend::kSeamless, "seamless"},
    {MosaicBlend::kBeeFree, "beefree"},      {MosaicBlend::kViews, "views"},
    {MosaicBlend::kPlainHeat, "plain-heat"}, {MosaicBlend::kBeeFreeHeat, "beefree-heat"}};
constexpr std::span<const EnumName<MosaicBlend>> EnumNames(MosaicBlend) { return kMosaicBlendNames; }
inline constexpr int kBeeFreeSlots = 5;
// "plain,seamless,beefree" -> the blends in that order, each once; an error naming a word that is not a blend.
Result<std::vector<MosaicBlend>> ParseMosaicBlends(const std::string& list);

struct MosaicLayer {
  std::string name;   // file stem and label: "mosaic" (optimised), "odometry"
  std::string label;  // shown in the page
  std::vector<std::optional<Affine2>> poses;  // parallel to scan.frames
  MosaicBlend blend = MosaicBlend::kPlain;
  // Grey-level model of seamless / beefree / views (null: raw levels).
  std::shared_ptr<const Photometry> photometry;
  // Further scans of the same comb drawn into the same layer after the
  // scan's own frames (`combwatch fuse`): their poses are in this layer's
  // world, their frames the size of the scan's.
  struct Part {
    std::shared_ptr<const Scan> scan;
    std::vector<std::optional<Affine2>> poses;  // parallel to scan->frames
    std::shared_ptr<const Photometry> photometry;
  };
  std::vector<Part> more;
};

struct MosaicReport {
  struct Layer {
    std::string name;
    int width = 0, height = 0;  // output pixels
    size_t frames = 0;          // frames drawn
  };
  std::vector<Layer> layers;
  std::vector<ScanIssue> issues;  // frames that could not be read (left out)
  double origin_x = 0, origin_y = 0;  // world px of the centre of output pixel (0, 0)
  double seconds = 0;
};

// done/total count frame draws (a frame drawn into two bands counts twice).
using MosaicProgress = std::function<void(size_t done, size_t total)>;

// preview.png of a mosaic folder and where it lies (preview.json).
struct MosaicPreview {
  std::filesystem::path png;
  std::string layer;
  int width = 0, height = 0;                 // preview px
  std::array<double, 2> origin{};            // world px of the centre of preview pixel (0, 0)
  std::array<double, 2> pixel_size{1, 1};    // world px per preview px, x and y
};
// nullopt when `dir` has no preview.png + preview.json (an older map, or
// none); an Error naming the file when preview.json is malformed.
Result<std::optional<MosaicPreview>> ReadMosaicPreview(const std::filesystem::path& dir);

// The frames a composite (seamless, beefree, views) draws. Along a row of a
// dense scan a comb point is seen by tens of frames (the hive layout: 40, a
// frame every 48 px); a few of them, spread over the row's time, carry all
// there is to know about the bees, and every frame drawn costs a decode and
// a pass over its pixels. In capture order a frame is kept when its centre
// lies at least its extent along the step over `views` from the last frame
// kept (so a point keeps about `views` views along a row), or when it ends a
// run (the next frame is as far from it: a row's last frame), or is the
// last; the others become nullopt. views <= 0 keeps every frame.
std::vector<std::optional<Affine2>> ThinPoses(const std::vector<std::optional<Affine2>>& poses, int width, int height,
                                              int views);
inline constexpr int kCompositeViews = 16;

// The layers of one pose set, one per blend: plain is named `plain_name`
// (labelled `plain_label`), the others by their blend's name. The photometry
// is estimated once (EstimatePhotometry, under these poses) when a blend
// needs it; its unreadable frames go to `issues` (may be null). `photometry`
// (may be null) receives it. The composites and their photometry draw the
// frames ThinPoses(poses, ..., composite_views) keeps; plain draws every frame.
Result<std::vector<MosaicLayer>> PoseSetLayers(const Scan& scan, const std::vector<std::optional<Affine2>>& poses,
                                               const std::vector<MosaicBlend>& blends, const std::string& plain_name,
                                               const std::string& plain_label, const PhotometryOptions& photometry_options,
                                               std::vector<ScanIssue>* issues,
                                               std::shared_ptr<const Photometry>* photometry = nullptr,
                                               int composite_views = kCompositeViews);

// One layer as a single 8-bit PNG at the canvas of `layer` alone (the whole
// image in memory: for scans whose mosaic fits), with `png` + ".json" beside
// it: {"format": "combwatch-mosaic-png/1", "layer", "blend", "width",
// "height", "origin": world px of the centre of pixel (0, 0), "pixel_size":
// world px per pixel [x, y]}. Written to temporary names and renamed.
struct FlatMosaic {
  int width = 0, height = 0;
  double origin_x = 0, origin_y = 0, pixel_size = 1;
  size_t frames = 0;
  std::vector<ScanIssue> issues;
};
Result<FlatMosaic> WriteMosaicPng(const Scan& scan, const MosaicLayer& layer, const MosaicOptions& options,
                                  const std::filesystem::path& png);

Result<MosaicReport> WriteMosaic(const Scan& scan, const std::vector<MosaicLayer>& layers,
                                 const MosaicOptions& options, const std::filesystem::path& out_dir,
                                 const MosaicProgress& progress = nullptr);

}  // namespace combwatch
