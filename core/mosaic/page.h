// index.html of a mosaic folder: the Deep Zoom layers in OpenSeadragon.
//
// The page expects, beside it, `openseadragon/openseadragon.min.js` (+ images/)
// and each layer's `<name>_files/` pyramid (JPEG tiles). The layers' Deep Zoom
// descriptors are inlined, so the page makes no XHR: it works served over
// HTTP (`combwatch serve DIR`) and also opened from disk. One layer shows at a
// time (radio buttons, keys 1..9, or `#layer=<name>` in the URL); all share one
// canvas, so switching keeps the view. For tests and operators the page keeps
// its state in the DOM: #status carries data-tiles-loaded, data-tiles-failed,
// data-errors (script errors, failed layers and tiles, unhandled rejections)
// and data-layer (the layer shown).
#pragma once

#include <cstddef>
#include <string>
#include <vector>

namespace combwatch {

struct PageLayer {
  std::string name;   // file stem
  std::string label;  // shown
  int width = 0, height = 0;
  size_t frames = 0;
};

struct PageOptions {
  std::string title;  // the scan id
  int tile_size = 254;
  int tile_overlap = 1;
  double scale = 1;                   // output px per world px
  double origin_x = 0, origin_y = 0;  // world px of output pixel (0, 0)
};

// The whole HTML document. Text from data (title, labels) is escaped.
std::string MosaicPageHtml(const PageOptions& options, const std::vector<PageLayer>& layers);

}  // namespace combwatch
