#include "core/mosaic/page.h"

#include <nlohmann/json.hpp>

#include "core/io/html.h"

namespace combwatch {
namespace {

// The page. @TITLE@ and @CONFIG@ are replaced; everything else is static.
constexpr const char* kPage = R"html(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>combwatch map: @TITLE@</title>
<script>
// Installed before anything else runs, so that every failure of the page is
// counted in #status (data-errors) and listed for the operator.
window.combwatchState = { tilesLoaded: 0, tilesFailed: 0, errors: [], layer: "" };
window.combwatchShow = function () {
  var s = window.combwatchState, el = document.getElementById("status");
  if (!el) return;
  el.setAttribute("data-tiles-loaded", String(s.tilesLoaded));
  el.setAttribute("data-tiles-failed", String(s.tilesFailed));
  el.setAttribute("data-errors", String(s.errors.length));
  el.setAttribute("data-layer", s.layer);
  el.textContent = s.tilesLoaded + " tiles" + (s.errors.length ? " | " + s.errors.length + " errors: " + s.errors.join("; ") : "");
  el.className = s.errors.length ? "bad" : "";
};
window.combwatchError = function (what) {
  window.combwatchState.errors.push(String(what));
  window.combwatchShow();
};
window.addEventListener("error", function (e) {
  var t = e.target;
  window.combwatchError(e.message || ("cannot load " + ((t && (t.src || t.href)) || "a resource")));
}, true);
window.addEventListener("unhandledrejection", function (e) { window.combwatchError("unhandled rejection: " + e.reason); });
document.addEventListener("DOMContentLoaded", function () { window.combwatchShow(); });
</script>
<style>
  html, body { margin: 0; height: 100%; background: #111; color: #ddd; font: 14px/1.4 system-ui, sans-serif; }
  #bar { display: flex; gap: 1.5em; align-items: center; padding: 0.4em 0.8em; background: #222; height: 2em; box-sizing: content-box; }
  #bar .title { font-weight: 600; }
  #bar label { cursor: pointer; margin-right: 1em; }
  #status { margin-left: auto; color: #9a9; font-variant-numeric: tabular-nums; }
  #status.bad { color: #f77; }
  #where { color: #aaa; font-variant-numeric: tabular-nums; min-width: 16em; }
  #viewer { position: absolute; top: 2.8em; bottom: 0; left: 0; right: 0; }
</style>
</head>
<body>
<div id="bar">
  <span class="title">@TITLE@</span>
  <span id="layers"></span>
  <span id="where"></span>
  <span id="status" data-tiles-loaded="0" data-tiles-failed="0" data-errors="0" data-layer="">loading</span>
</div>
<div id="viewer"></div>
<script type="application/json" id="mosaic-config">@CONFIG@</script>
<script src="openseadragon/openseadragon.min.js"></script>
<script>
(function () {
  "use strict";
  var state = window.combwatchState;
  var config = JSON.parse(document.getElementById("mosaic-config").textContent);
  var names = config.layers.map(function (l) { return l.name; });
  var fromHash = (location.hash.match(/layer=([A-Za-z0-9_-]+)/) || [])[1];
  var current = Math.max(0, names.indexOf(fromHash));
  var items = [];

  var viewer = OpenSeadragon({
    id: "viewer",
    prefixUrl: "openseadragon/images/",
    drawer: "canvas",          // no WebGL: plain 2D canvas works everywhere, headless included
    showNavigator: true,
    navigatorPosition: "BOTTOM_RIGHT",
    maxZoomPixelRatio: 4,
    visibilityRatio: 0.2,
    gestureSettingsMouse: { clickToZoom: false }
  });
  viewer.addHandler("tile-loaded", function () { state.tilesLoaded++; window.combwatchShow(); });
  viewer.addHandler("tile-load-failed", function (e) {
    state.tilesFailed++;
    window.combwatchError("tile failed: " + (e.message || (e.tile && e.tile.getUrl && e.tile.getUrl())));
  });
  viewer.addHandler("add-item-failed", function (e) { window.combwatchError("layer failed: " + e.message); });

  // The URL follows the operator's choice only: rewriting it while the page
  // loads would count as a navigation (and spoils headless screenshots).
  function show(i, byOperator) {
    current = i;
    items.forEach(function (item, j) { if (item) item.setOpacity(j === i ? 1 : 0); });
    state.layer = names[i];
    var radio = document.getElementById("layer-" + names[i]);
    if (radio) radio.checked = true;
    if (byOperator && history.replaceState) history.replaceState(null, "", "#layer=" + names[i]);
    window.combwatchShow();
  }

  var picker = document.getElementById("layers");
  config.layers.forEach(function (layer, i) {
    var label = document.createElement("label");
    var radio = document.createElement("input");
    radio.type = "radio";
    radio.name = "layer";
    radio.id = "layer-" + layer.name;
    radio.addEventListener("change", function () { show(i, true); });
    label.appendChild(radio);
    label.appendChild(document.createTextNode(" " + (i + 1) + " " + layer.label + " (" + layer.frames + " frames)"));
    picker.appendChild(label);
    viewer.addTiledImage({
      tileSource: {
        Image: {
          xmlns: "http://schemas.microsoft.com/deepzoom/2008",
          Url: layer.name + "_files/",
          Format: "jpg",
          Overlap: String(config.tileOverlap),
          TileSize: String(config.tileSize),
          Size: { Width: String(layer.width), Height: String(layer.height) }
        }
      },
      x: 0, y: 0, width: 1,
      opacity: i === current ? 1 : 0,   // hidden layers load no tiles
      success: function (e) { items[i] = e.item; show(current); }
    });
  });
  // A window resized after the first draw (headless screenshots, a docked
  // browser) is redrawn at once rather than at the next interaction.
  window.addEventListener("resize", function () { viewer.forceRedraw(); });
  document.addEventListener("keydown", function (e) {
    var k = parseInt(e.key, 10);
    if (k >= 1 && k <= names.length) show(k - 1, true);
  });

  // World pixel under the pointer: origin + image pixel / scale.
  var where = document.getElementById("where");
  new OpenSeadragon.MouseTracker({
    element: viewer.canvas,
    moveHandler: function (e) {
      var item = items[current];
      if (!item) return;
      var p = item.viewerElementToImageCoordinates(e.position);
      where.textContent = "world x " + (config.origin[0] + p.x / config.scale).toFixed(0) +
                          "  y " + (config.origin[1] + p.y / config.scale).toFixed(0) + " px";
    }
  });
  show(current);
})();
</script>
</body>
</html>
)html";

// Fills the template's placeholders in one pass over the template, so text
// from data that happens to contain a placeholder is left as it is.
}  // namespace

std::string MosaicPageHtml(const PageOptions& options, const std::vector<PageLayer>& layers) {
  nlohmann::json config;
  config["title"] = options.title;
  config["tileSize"] = options.tile_size;
  config["tileOverlap"] = options.tile_overlap;
  config["scale"] = options.scale;
  config["origin"] = {options.origin_x, options.origin_y};
  config["layers"] = nlohmann::json::array();
  for (const auto& l : layers)
    config["layers"].push_back(
        {{"name", l.name}, {"label", l.label}, {"width", l.width}, {"height", l.height}, {"frames", l.frames}});
  return FillTemplate(kPage, {{"@TITLE@", EscapeHtml(options.title)}, {"@CONFIG@", ScriptSafeJson(config)}});
}

}  // namespace combwatch
