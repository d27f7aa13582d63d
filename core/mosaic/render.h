// The canvas and the band renderer behind WriteMosaic (mosaic.h), without
// libvips: what the map's tests and the unit tests look at pixel by pixel.
//
// Output pixel (x, y) has its centre at world pixel
//   (origin_x + x / scale, origin_y + y / scale),
// so a frame pixel (u, v) of pose T lands at output scale * (T(u, v) - origin).
// The canvas is the union of every layer's warped frame extents (pixel
// centres +- 0.5), widened to whole output pixels.
#pragma once

#include <cstddef>
#include <functional>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/mosaic/mosaic.h"
#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

struct MosaicCanvas {
  double origin_x = 0, origin_y = 0;  // world px at the centre of output pixel (0, 0)
  double scale = 1;                   // output px per world px
  int width = 0, height = 0;          // output px

  // Frame pixels -> output pixels for a frame of pose `pose`.
  Affine2 FrameToCanvas(const Affine2& pose) const;
};

// A pose the renderer can draw: finite, with a determinant not near zero.
bool DrawablePose(const Affine2& pose);

// The shared canvas of `layers`. An error when no layer has a drawable pose,
// or the canvas would exceed options.max_canvas_side_px / max_canvas_pixels
// (the message names the frame that lies farthest out).
Result<MosaicCanvas> PlanCanvas(const Scan& scan, const std::vector<MosaicLayer>& layers,
                                const MosaicOptions& options);

// Output rows [y, y + rows) of one band, CV_8UC1 of canvas.width columns.
// The sink returns an error to stop the rendering.
using BandSink = std::function<Status(int y, const cv::Mat& band)>;

struct LayerRender {
  size_t frames_drawn = 0;        // frames drawn at least once
  std::vector<ScanIssue> issues;  // unreadable frames, singular poses (once each)
};

// Frame draws (a frame in two bands counts twice) RenderLayer makes for `layer`.
size_t CountLayerDraws(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                       const MosaicOptions& options);

// Renders `layer` on `canvas` top band first, each band from the frames that
// reach it in capture order (later on top), and hands every band to `sink`.
// `on_draw` (may be empty) is called after each frame draw.
// With a beefree layer, `views_sink` (may be empty) also receives each band
// of the views layer of the same poses, from the same reservoir: one pass
// for both.
Result<LayerRender> RenderLayer(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                                const MosaicOptions& options, const BandSink& sink,
                                const std::function<void()>& on_draw = nullptr, const BandSink& views_sink = nullptr);

// The whole of `layer` on `canvas` as one CV_8UC1 image, its bands stacked:
// for canvases that fit in memory (the flat export, fuse's low-resolution
// mosaics). `render` (may be null) receives what RenderLayer reports.
Result<cv::Mat> RenderImage(const Scan& scan, const MosaicLayer& layer, const MosaicCanvas& canvas,
                            const MosaicOptions& options, LayerRender* render = nullptr);

}  // namespace combwatch
