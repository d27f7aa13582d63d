#include "diagnostics/report/report_page.h"

#include "core/io/html.h"

namespace combwatch {
namespace {

// @TITLE@ (escaped text) and @DATA@ (ReportData, script-safe) are replaced;
// the rest is static. The script draws from the data alone: the comb on a
// canvas, the series with uPlot, and every figure again in a table whose
// cells carry the full-precision value in data-v (what the page test reads).
constexpr const char* kPage = R"html(<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>@TITLE@</title>
<script>
// Installed first: every failure of the page is counted in #status.
window.reportErrors = [];
window.addEventListener("error", function (e) { window.reportErrors.push(String(e.message || e)); });
</script>
<link rel="stylesheet" href="uplot/uPlot.min.css">
<script src="uplot/uPlot.iife.min.js"></script>
<style>
body { font: 14px/1.4 system-ui, sans-serif; margin: 0 1.5em 3em; color: #222; max-width: 1200px; }
h1 { font-size: 1.4em; margin: 0.8em 0 0.2em; }
h2 { font-size: 1.15em; margin: 1.6em 0 0.4em; border-bottom: 1px solid #ccc; }
.sub { color: #555; }
table { border-collapse: collapse; margin: 0.4em 0; font-variant-numeric: tabular-nums; }
td, th { padding: 2px 8px; border-bottom: 1px solid #eee; text-align: right; }
th { background: #f4f4f4; }
td.t, th.t { text-align: left; }
.OK { color: #1a7f37; } .WARN { color: #b35900; } .ERROR { color: #c62828; font-weight: bold; } .STALE { color: #777; }
.badge { display: inline-block; padding: 1px 8px; border-radius: 3px; color: #fff; }
.badge.OK { background: #1a7f37; color: #fff; } .badge.WARN { background: #b35900; color: #fff; }
.badge.ERROR { background: #c62828; color: #fff; } .badge.STALE { background: #777; color: #fff; }
.legend span { display: inline-block; margin-right: 1.2em; }
.swatch { display: inline-block; width: 12px; height: 12px; vertical-align: middle; margin-right: 4px; }
details { margin: 0.4em 0; }
.plots { display: flex; flex-wrap: wrap; gap: 1em; }
#status.bad { color: #c62828; }
#comb-wrap { position: relative; display: inline-block; max-width: 100%; border: 1px solid #ccc; overflow: hidden; line-height: 0; }
canvas#comb { position: relative; z-index: 1; display: block; max-width: 100%; }
img#comb-preview { position: absolute; z-index: 0; opacity: 0.85; }
</style>
</head>
<body>
<script type="application/json" id="report-data">@DATA@</script>
<h1 id="title"></h1>
<div class="sub" id="subtitle"></div>
<div class="sub" id="links"></div>
<div class="sub" id="status" data-ready="0" data-errors="0" data-plots="0"></div>

<h2>Verdict</h2>
<div id="verdict"></div>
<table id="health"><thead><tr><th class="t">rule</th><th class="t">status</th><th>measured</th><th>warn</th><th>error</th><th class="t">what it means</th></tr></thead><tbody></tbody></table>

<h2>The comb</h2>
<div class="sub" id="comb-caption"></div>
<div id="comb-wrap"><img id="comb-preview" alt="" hidden><canvas id="comb" width="1100" height="500"></canvas></div>
<div class="legend" id="comb-legend"></div>
<h3>Pairs not accepted</h3>
<table id="failures"><thead><tr><th>i</th><th>j</th><th>row</th><th class="t">reason</th><th>e_grad</th><th>occlusion</th></tr></thead><tbody></tbody></table>
<div class="sub" id="failures-more"></div>

<h2>Drift per step</h2>
<div class="sub" id="drift-model"></div>
<table id="drift-fit"><thead><tr><th class="t">axis</th><th>scale error, %</th><th>&plusmn;</th><th>forward rows, %</th><th>reverse rows, %</th><th>residual rms, px</th><th>pairs</th></tr></thead><tbody></tbody></table>
<div class="sub" id="backlash"></div>
<table id="directions"><thead><tr><th class="t">direction</th><th>pairs</th><th>success</th><th>drift x, px/step</th><th>drift y, px/step</th></tr></thead><tbody></tbody></table>
<div class="plots"><div id="plot-drift-x"></div><div id="plot-drift-y"></div></div>

<h2>Affine deviation along the scan</h2>
<div class="plots"><div id="plot-affine-frame"></div><div id="plot-affine-time"></div></div>

<h2>Distributions</h2>
<div class="plots"><div id="plot-hist-correction"></div><div id="plot-hist-egrad"></div></div>
<table id="summary"><thead><tr><th class="t">figure</th><th>median</th><th>mean</th><th>p95</th><th>count</th></tr></thead><tbody></tbody></table>

<h2>Trend</h2>
<div class="sub" id="trend-caption"></div>
<div class="plots"><div id="plot-trend"></div></div>
<table id="trend"><thead><tr><th class="t">scan</th><th class="t">ended (UTC)</th><th>success</th><th>correction median, px</th><th>drift fwd x</th><th>drift rev x</th><th>affine median</th><th class="t">health</th></tr></thead><tbody></tbody></table>

<h2>Every pair</h2>
<details id="every-pair"><summary>Adjacent pairs (copyable table)</summary>
<table id="pairs"><thead><tr><th>i</th><th>j</th><th>row</th><th class="t">dir</th><th class="t">accepted</th><th>corr x, px</th><th>corr y, px</th><th>|corr|, px</th><th>e_grad</th><th>rotation, mrad</th><th>scale dev, 1e-3</th><th>shear, 1e-3</th><th>occlusion</th><th class="t">failure</th></tr></thead><tbody></tbody></table>
</details>

<script>
(function () {
"use strict";
var D = JSON.parse(document.getElementById("report-data").textContent);
var diag = D.diagnostics, S = diag.summary;
var status = document.getElementById("status");
var plots = 0;

function el(tag, attrs, text) {
  var e = document.createElement(tag);
  for (var k in (attrs || {})) e.setAttribute(k, attrs[k]);
  if (text !== undefined) e.textContent = text;
  return e;
}
function fmt(v, digits) {
  if (v === null || v === undefined || (typeof v === "number" && !isFinite(v))) return "\u2013";
  return typeof v === "number" ? v.toFixed(digits === undefined ? 3 : digits) : String(v);
}
// A number cell: shown rounded, the exact value in data-v.
function num(v, digits) {
  var td = el("td", {"data-v": (v === null || v === undefined) ? "" : String(v)}, fmt(v, digits));
  return td;
}
function txt(v, cls) { var td = el("td", {"class": "t" + (cls ? " " + cls : "")}, v); return td; }
function row(tbody, cells, attrs) { var tr = el("tr", attrs || {}); cells.forEach(function (c) { tr.appendChild(c); }); tbody.appendChild(tr); return tr; }
function body(id) { return document.querySelector("#" + id + " tbody"); }
function plot(id, opts, data) {
  opts.width = opts.width || 540; opts.height = opts.height || 260;
  new uPlot(opts, data, document.getElementById(id));
  plots += 1;
}

// ---- header ----
var sc = D.scan;
document.getElementById("title").textContent = "Scan " + sc.scan_id;
document.getElementById("subtitle").textContent = "robot " + (sc.robot || "?") + ", side " + (sc.side || "?") + ", " +
  S.frames + " frames in " + S.rows + " rows, " + S.pairs + " adjacent pairs, " + S.successes + " accepted (" +
  (100 * S.success_ratio).toFixed(1) + " %), bee weighting from " + (diag.heatmaps || "none");
var links = document.getElementById("links");
links.appendChild(el("a", {href: D.links.diagnostics}, "diagnostics.json"));
if (D.links.mosaic) { links.appendChild(document.createTextNode(" \u00b7 ")); links.appendChild(el("a", {href: D.links.mosaic}, "mosaic")); }
if (D.links.fused) { links.appendChild(document.createTextNode(" \u00b7 ")); links.appendChild(el("a", {href: D.links.fused}, "fused map")); }

// ---- verdict ----
var MEANING = {
  registration_success: "share of adjacent pairs registered and accepted; a drop means blur, focus loss, vibration or dirt on the glass",
  odometry_drift: "signed mean correction per step, per axis and direction: the gantry's reported step is off (scale) or it lags on reversal (backlash)",
  odometry_correction: "median size of the correction between the gantry's step and the measured one",
  mount_affine: "median rotation/scale/shear between neighbours: a loose mount or a tilted camera",
  scan_pairs: "too few adjacent pairs to judge the scan"
};
var worst = "OK", order = {OK: 0, STALE: 1, WARN: 2, ERROR: 3};
D.health.rules.forEach(function (r) {
  if (order[r.status] > order[worst]) worst = r.status;
  var warn = null, err = null;
  r.levels.forEach(function (l) { if (l.level === "WARN") warn = l.value; if (l.level === "ERROR") err = l.value; });
  row(body("health"), [txt(r.rule), txt(r.status, r.status), num(r.value, 3), num(warn, 3), num(err, 3),
    txt((r.reason ? r.reason + ": " : "") + (MEANING[r.rule] || ""))], {"data-rule": r.rule, "data-status": r.status});
});
var verdict = document.getElementById("verdict");
verdict.appendChild(el("span", {"class": "badge " + worst, id: "worst"}, worst));
verdict.appendChild(document.createTextNode(D.health.source === "history"
  ? "  the rules as this scan left them; the daemon recorded: " + D.health.recorded
  : "  the scan rules evaluated on this scan with the shipped thresholds"));

// ---- pairs ----
var adjacent = diag.pairs.filter(function (p) { return p.kind === "intra" && p.step === 1; });
function pairRows() {
  var tb = body("pairs");
  if (tb.children.length) return;
  adjacent.forEach(function (p) {
    var c = p.correction_px, n = Math.hypot(c[0], c[1]);
    row(tb, [num(p.i, 0), num(p.j, 0), num(p.row, 0), txt(p.direction), txt(p.success ? "yes" : "no"),
      num(c[0], 3), num(c[1], 3), num(n, 3), num(p.e_grad, 4), num(1e3 * p.rotation_rad, 3), num(1e3 * p.scale_deviation, 3),
      num(1e3 * p.shear, 3), num(p.occlusion, 2), txt(p.failure || "")],
      {"data-i": p.i, "data-j": p.j, "data-success": p.success ? "1" : "0"});
  });
}
// A long scan's table is built when it is opened: 9000 rows of 14 cells
// would double the time the page takes to open.
if (adjacent.length <= 2000) pairRows();
else document.getElementById("every-pair").addEventListener("toggle", pairRows);
// The first 500 failures as rows (thousands of rows would double the time
// the page takes to open); the rest are in the pairs table and diagnostics.json.
var failed = adjacent.filter(function (p) { return !p.success; }), kFailureRows = 500;
failed.slice(0, kFailureRows).forEach(function (p) {
  row(body("failures"), [num(p.i, 0), num(p.j, 0), num(p.row, 0), txt(p.failure || "declined"),
    num(p.e_grad, 4), num(p.occlusion, 2)], {"data-i": p.i, "data-j": p.j});
});
if (failed.length > kFailureRows) {
  var more = document.getElementById("failures-more");
  more.setAttribute("data-more", String(failed.length - kFailureRows));
  more.textContent = "and " + (failed.length - kFailureRows) + " more: every pair is in the table of adjacent pairs below and in diagnostics.json";
}

// ---- the comb ----
(function drawComb() {
  var canvas = document.getElementById("comb"), ctx = canvas.getContext("2d");
  var w = sc.width, h = sc.height, byIndex = {};
  D.frames.forEach(function (f) { if (f.pose) byIndex[f.index] = f; });
  function apply(P, u, v) { return [P[0] * u + P[1] * v + P[2], P[3] * u + P[4] * v + P[5]]; }
  var xs = [], ys = [];
  D.frames.forEach(function (f) {
    if (!f.pose) return;
    [[0, 0], [w, 0], [w, h], [0, h]].forEach(function (q) { var p = apply(f.pose, q[0], q[1]); xs.push(p[0]); ys.push(p[1]); });
  });
  if (!xs.length) { document.getElementById("comb-caption").textContent = "no frame has a position"; return; }
  var x0 = Math.min.apply(null, xs), x1 = Math.max.apply(null, xs), y0 = Math.min.apply(null, ys), y1 = Math.max.apply(null, ys);
  var pad = 20, scale = (canvas.width - 2 * pad) / Math.max(1, x1 - x0);
  canvas.height = Math.ceil((y1 - y0) * scale + 2 * pad);
  function toCanvas(p) { return [pad + (p[0] - x0) * scale, pad + (p[1] - y0) * scale]; }
  // The map's mosaic preview under the footprints, placed by its world
  // coordinates (preview.json): an <img> behind the canvas, sized in percent
  // of the canvas so that both scale together.
  if (D.preview) {
    var pv = D.preview, img = document.getElementById("comb-preview");
    var tl = toCanvas([pv.origin[0] - 0.5 * pv.pixel_size[0], pv.origin[1] - 0.5 * pv.pixel_size[1]]);
    var box = [tl[0], tl[1], pv.width * pv.pixel_size[0] * scale, pv.height * pv.pixel_size[1] * scale];
    status.setAttribute("data-preview", "loading");
    status.setAttribute("data-preview-box", box.map(function (v) { return v.toFixed(1); }).join(","));
    img.style.left = (100 * box[0] / canvas.width) + "%";
    img.style.top = (100 * box[1] / canvas.height) + "%";
    img.style.width = (100 * box[2] / canvas.width) + "%";
    img.style.height = (100 * box[3] / canvas.height) + "%";
    img.onload = function () { status.setAttribute("data-preview", "drawn"); };
    img.onerror = function () {
      window.reportErrors.push("the mosaic preview " + pv.href + " did not load");
      status.setAttribute("data-preview", "failed");
      status.setAttribute("data-errors", String(window.reportErrors.length));
    };
    img.hidden = false;
    img.src = pv.href;
  } else {
    status.setAttribute("data-preview", "none");
  }
  // Occlusion: the mean bee share of the pairs a frame is in.
  var occ = {};
  adjacent.forEach(function (p) { [p.i, p.j].forEach(function (k) { (occ[k] = occ[k] || []).push(p.occlusion); }); });
  D.frames.forEach(function (f) {
    if (!f.pose) return;
    var o = occ[f.index] ? occ[f.index].reduce(function (a, b) { return a + b; }, 0) / occ[f.index].length : 0;
    ctx.beginPath();
    [[0, 0], [w, 0], [w, h], [0, h]].forEach(function (q, k) { var c = toCanvas(apply(f.pose, q[0], q[1])); if (k) ctx.lineTo(c[0], c[1]); else ctx.moveTo(c[0], c[1]); });
    ctx.closePath();
    // Over the mosaic the shading is lighter: footprints overlap about four
    // deep along a row, and the comb must stay visible through them.
    ctx.fillStyle = "rgba(230, 140, 20, " + ((D.preview ? 0.15 : 0.55) * o).toFixed(3) + ")";
    ctx.fill();
    ctx.strokeStyle = "rgba(0, 0, 0, 0.25)";
    ctx.stroke();
  });
  // Corrections as arrows from the pair's midpoint, coloured by size against
  // the odometry_correction levels; failures as crosses coloured by reason.
  var levels = {warn: 2, error: 5};
  D.health.rules.forEach(function (r) { if (r.rule === "odometry_correction") r.levels.forEach(function (l) { if (l.level === "WARN") levels.warn = l.value; if (l.level === "ERROR") levels.error = l.value; }); });
  function colour(n) { return n <= levels.warn / 2 ? "#1565c0" : n <= levels.warn ? "#2e7d32" : n <= levels.error ? "#ef6c00" : "#c62828"; }
  var norms = adjacent.filter(function (p) { return p.success; }).map(function (p) { return Math.hypot(p.correction_px[0], p.correction_px[1]); }).sort(function (a, b) { return a - b; });
  var p95 = norms.length ? norms[Math.min(norms.length - 1, Math.floor(0.95 * norms.length))] : 1;
  var gain = 40 / Math.max(p95, 1e-3);  // the 95th percentile is drawn 40 canvas px long
  var reasons = {}, palette = ["#6a1b9a", "#c62828", "#00838f", "#5d4037", "#ad1457", "#283593", "#9e9d24", "#37474f"];
  function centre(f) { return toCanvas(apply(f.pose, w / 2, h / 2)); }
  adjacent.forEach(function (p) {
    var a = byIndex[p.i], b = byIndex[p.j];
    if (!a || !b) return;
    var ca = centre(a), cb = centre(b), m = [(ca[0] + cb[0]) / 2, (ca[1] + cb[1]) / 2];
    if (p.success) {
      var c = p.correction_px, n = Math.hypot(c[0], c[1]);
      ctx.strokeStyle = ctx.fillStyle = colour(n);
      ctx.lineWidth = 2;
      var e = [m[0] + c[0] * gain, m[1] + c[1] * gain];
      ctx.beginPath(); ctx.moveTo(m[0], m[1]); ctx.lineTo(e[0], e[1]); ctx.stroke();
      ctx.beginPath(); ctx.arc(e[0], e[1], 2.5, 0, 2 * Math.PI); ctx.fill();
    } else {
      var reason = p.failure || "declined";
      if (!(reason in reasons)) reasons[reason] = {colour: palette[Object.keys(reasons).length % palette.length], count: 0};
      reasons[reason].count += 1;
      ctx.strokeStyle = reasons[reason].colour;
      ctx.lineWidth = 2.5;
      ctx.beginPath(); ctx.moveTo(m[0] - 6, m[1] - 6); ctx.lineTo(m[0] + 6, m[1] + 6); ctx.moveTo(m[0] + 6, m[1] - 6); ctx.lineTo(m[0] - 6, m[1] + 6); ctx.stroke();
    }
  });
  document.getElementById("comb-caption").textContent = "frame footprints from " + D.pose_source +
    (D.preview ? " over the map's mosaic (layer " + D.preview.layer + ")" : "") +
    "; each accepted adjacent pair's odometry correction is an arrow from the pair's midpoint, " + (gain).toFixed(1) +
    " canvas px per image px; shading: bee occlusion of the frame's pairs";
  var legend = document.getElementById("comb-legend");
  [["#1565c0", "\u2264 " + levels.warn / 2 + " px"], ["#2e7d32", "\u2264 " + levels.warn + " px"], ["#ef6c00", "\u2264 " + levels.error + " px"], ["#c62828", "> " + levels.error + " px"]].forEach(function (s) {
    var span = el("span"); span.appendChild(el("span", {"class": "swatch", style: "background:" + s[0]})); span.appendChild(document.createTextNode(s[1])); legend.appendChild(span);
  });
  Object.keys(reasons).forEach(function (r) {
    var span = el("span", {"data-reason": r}); span.appendChild(el("span", {"class": "swatch", style: "background:" + reasons[r].colour}));
    span.appendChild(document.createTextNode("\u2715 " + r + " (" + reasons[r].count + ")")); legend.appendChild(span);
  });
})();

// ---- drift ----
var fit = D.drift_fit;
document.getElementById("drift-model").textContent = "Scale model: " + fit.scale_model +
  ". A scale error makes forward and reverse rows drift with opposite signs; one direction alone points at that direction's drive.";
["x", "y"].forEach(function (axis) {
  var f = fit[axis];
  function pct(v) { return v === null ? null : 100 * v; }
  row(body("drift-fit"), [txt(axis), num(pct(f.scale_error), 3), num(pct(f.scale_error_sd), 3), num(pct(f.forward), 3),
    num(pct(f.reverse), 3), num(f.residual_rms_px, 3), num(f.pairs, 0)], {"data-axis": axis});
});
var bl = fit.backlash;
document.getElementById("backlash").appendChild(el("span", {id: "backlash-value", "data-v": bl.measured ? String(bl.backlash_px) : ""},
  bl.measured ? "Backlash along x: " + fmt(bl.backlash_px, 3) + " ± " + fmt(bl.backlash_sd_px, 3) + " px over " + bl.frames +
    " frames (" + fit.backlash_model + ")."
  : "Backlash: not measured. It cancels within a row and shows only between rows of opposite direction: give the map (--map)."));
[["forward", S.by_direction.forward], ["reverse", S.by_direction.reverse]].forEach(function (d) {
  row(body("directions"), [txt(d[0]), num(d[1].pairs, 0), num(d[1].success_ratio, 3), num(d[1].drift_px_per_step[0], 3), num(d[1].drift_px_per_step[1], 3)], {"data-direction": d[0]});
});
[0, 1].forEach(function (a) {
  var ok = adjacent.filter(function (p) { return p.success; });
  var xsd = ok.map(function (p, k) { return k; });
  var fwd = ok.map(function (p) { return p.direction === "forward" ? p.correction_px[a] : null; });
  var rev = ok.map(function (p) { return p.direction === "reverse" ? p.correction_px[a] : null; });
  plot(a ? "plot-drift-y" : "plot-drift-x", {
    title: "signed correction per step, " + (a ? "y" : "x") + " (px)",
    scales: {x: {time: false}},
    axes: [{label: "accepted adjacent pair, scan order"}, {label: "px"}],
    series: [{label: "pair"},
      {label: "forward rows", stroke: "#1565c0", paths: function () { return null; }, points: {show: true, size: 5, fill: "#1565c0"}},
      {label: "reverse rows", stroke: "#c62828", paths: function () { return null; }, points: {show: true, size: 5, fill: "#c62828"}}]
  }, [xsd, fwd, rev]);
});

// ---- affine along the scan ----
(function () {
  var ok = adjacent.filter(function (p) { return p.success; });
  var times = {};
  D.frames.forEach(function (f) { times[f.index] = f.t_s; });
  var series = [{label: "rotation, mrad", stroke: "#6a1b9a"}, {label: "scale deviation, 1e-3", stroke: "#00838f"}, {label: "shear, 1e-3", stroke: "#ef6c00"}];
  var values = [ok.map(function (p) { return 1e3 * p.rotation_rad; }), ok.map(function (p) { return 1e3 * p.scale_deviation; }), ok.map(function (p) { return 1e3 * p.shear; })];
  function pts(s) { return {label: s.label, stroke: s.stroke, width: 1, points: {show: true, size: 4}}; }
  plot("plot-affine-frame", {title: "against frame index", scales: {x: {time: false}}, axes: [{label: "frame i of the pair"}, {label: "x 1e-3"}],
    series: [{label: "frame"}].concat(series.map(pts))}, [ok.map(function (p) { return p.i; })].concat(values));
  plot("plot-affine-time", {title: "against time since the first frame", scales: {x: {time: false}}, axes: [{label: "s"}, {label: "x 1e-3"}],
    series: [{label: "s"}].concat(series.map(pts))}, [ok.map(function (p) { return times[p.i] || 0; })].concat(values));
})();

// ---- distributions ----
function histogram(id, title, values, threshold, thresholdLabel) {
  if (!values.length) return;
  var hi = Math.max(threshold || 0, Math.max.apply(null, values)) * 1.05 || 1, bins = 30, width = hi / bins;
  var xsh = [], counts = [];
  for (var k = 0; k < bins; ++k) { xsh.push((k + 0.5) * width); counts.push(0); }
  values.forEach(function (v) { counts[Math.min(bins - 1, Math.max(0, Math.floor(v / width)))] += 1; });
  plot(id, {title: title, scales: {x: {time: false}}, axes: [{}, {label: "pairs"}],
    series: [{}, {label: "pairs", stroke: "#1565c0", fill: "rgba(21, 101, 192, 0.25)", paths: uPlot.paths.bars({size: [0.9]})}],
    hooks: {draw: [function (u) {
      if (threshold === null) return;
      var x = u.valToPos(threshold, "x", true), c = u.ctx;
      c.save(); c.strokeStyle = "#c62828"; c.lineWidth = 2; c.setLineDash([6, 4]);
      c.beginPath(); c.moveTo(x, u.bbox.top); c.lineTo(x, u.bbox.top + u.bbox.height); c.stroke();
      c.fillStyle = "#c62828"; c.fillText(thresholdLabel, x + 4, u.bbox.top + 12); c.restore();
    }]}}, [xsh, counts]);
}
var corrWarn = null;
D.health.rules.forEach(function (r) { if (r.rule === "odometry_correction") r.levels.forEach(function (l) { if (l.level === "WARN") corrWarn = l.value; }); });
histogram("plot-hist-correction", "correction norm, accepted adjacent pairs (px)",
  adjacent.filter(function (p) { return p.success; }).map(function (p) { return Math.hypot(p.correction_px[0], p.correction_px[1]); }), corrWarn, "warn level");
histogram("plot-hist-egrad", "weighted gradient error E_grad, every adjacent pair",
  adjacent.map(function (p) { return p.e_grad; }), D.max_e_grad, "acceptance threshold " + D.max_e_grad);
[["correction norm, px", S.correction_px.norm], ["correction x, px", S.correction_px.x], ["correction y, px", S.correction_px.y],
 ["affine deviation", S.affine_deviation], ["rotation, rad", S.rotation_rad], ["scale deviation", S.scale_deviation], ["shear", S.shear]].forEach(function (s) {
  row(body("summary"), [txt(s[0]), num(s[1].median, 4), num(s[1].mean, 4), num(s[1].p95, 4), num(s[1].count, 0)], {"data-figure": s[0]});
});

// ---- trend ----
(function () {
  var t = D.trend;
  var caption = document.getElementById("trend-caption");
  if (!t.length) { caption.textContent = "no history given (combwatch report --history DB): no trend"; return; }
  caption.textContent = "the last " + t.length + " scans of robot " + (sc.robot || "?") + " side " + (sc.side || "?") + " in the history; this scan is the ringed point";
  t.forEach(function (p) {
    row(body("trend"), [txt(p.scan_id + (p["this"] ? " (this scan)" : "")), txt(new Date(1000 * p.end_s).toISOString().replace("T", " ").slice(0, 19)),
      num(p.success_ratio, 3), num(p.correction_median_px, 3), num(p.drift_forward_px[0], 3), num(p.drift_reverse_px[0], 3),
      num(p.affine_deviation_median, 4), txt(p.worst_health || "", p.worst_health || "")], {"data-scan": p.scan_id, "data-this": p["this"] ? "1" : "0"});
  });
  var xs = t.map(function (p) { return p.end_s; });
  var mine = t.findIndex(function (p) { return p["this"]; });
  plot("plot-trend", {title: "trend", width: 1100, scales: {x: {time: true}, r: {range: [0, 1]}},
    axes: [{}, {scale: "px", label: "px / step"}, {scale: "r", side: 1, label: "success ratio", grid: {show: false}}],
    series: [{},
      {label: "success ratio", scale: "r", stroke: "#1a7f37", points: {show: true}},
      {label: "correction median, px", scale: "px", stroke: "#1565c0", points: {show: true}},
      {label: "drift forward x, px/step", scale: "px", stroke: "#ef6c00", points: {show: true}},
      {label: "drift reverse x, px/step", scale: "px", stroke: "#c62828", points: {show: true}},
      {label: "affine deviation median x 100", scale: "px", stroke: "#6a1b9a", points: {show: true}}],
    hooks: {draw: [function (u) {
      if (mine < 0) return;
      var x = u.valToPos(xs[mine], "x", true), y = u.valToPos(t[mine].success_ratio, "r", true), c = u.ctx;
      c.save(); c.strokeStyle = "#000"; c.lineWidth = 2; c.beginPath(); c.arc(x, y, 9, 0, 2 * Math.PI); c.stroke(); c.restore();
    }]}},
    [xs, t.map(function (p) { return p.success_ratio; }), t.map(function (p) { return p.correction_median_px; }),
     t.map(function (p) { return p.drift_forward_px[0]; }), t.map(function (p) { return p.drift_reverse_px[0]; }),
     t.map(function (p) { return 100 * p.affine_deviation_median; })]);
})();

status.setAttribute("data-plots", String(plots));
status.setAttribute("data-errors", String(window.reportErrors.length));
status.setAttribute("data-ms", String(Math.round(performance.now())));  // navigation start to drawn
status.setAttribute("data-ready", "1");
status.textContent = window.reportErrors.length ? "errors: " + window.reportErrors.join("; ") : "";
if (window.reportErrors.length) status.className = "bad";
})();
</script>
</body>
</html>
)html";

}  // namespace

std::string ReportPageHtml(const std::string& title, const std::string& data_json) {
  return FillTemplate(kPage, {{"@TITLE@", title}, {"@DATA@", data_json}});
}

}  // namespace combwatch
