// combwatch mosaic: the Deep Zoom mosaic of a scan under a pose file and/or
// odometry, without the map command's registration (core/mosaic/mosaic.h).
// combwatch bench-mosaic: the renderer's memory and time on a large synthetic
// pose set (a scan's frames reused under a serpentine grid of poses).
#include <cstdio>
#include <cmath>
#include <fstream>
#include <map>
#include <string>

#include "core/io/atomic_file.h"
#include "core/io/json_file.h"
#include "core/mosaic/fuse.h"
#include "core/mosaic/mosaic.h"
#include "daemon/cli/cli_common.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct CommonMosaicArgs {
  std::string out;
  int composite_views = kCompositeViews;
  double scale = 1.0;
  int tile_size = 254;
  int band_height = 2048;
  int threads = 0;
  bool quiet = false;
};

void BindCommon(CLI::App& c, CommonMosaicArgs& a) {
  c.add_option("--out", a.out, "Folder to write the mosaic into (created; existing mosaic files are replaced)");
  c.add_option("--scale", a.scale, "Output px per frame px, (0, 1]")->capture_default_str();
  c.add_option("--tile-size", a.tile_size, "Deep Zoom tile size")->capture_default_str();
  c.add_option("--band-height", a.band_height, "Output rows rendered at once (bounds the memory)")
      ->capture_default_str();
  c.add_option("--threads", a.threads, "Frames decoded in parallel (default: all cores)");
  c.add_option("--composite-views", a.composite_views,
               "Seamless / bee-free / views layers: draw frames so that a point keeps about this many views along "
               "a row (0: every frame)")
      ->capture_default_str()
      ->check(CLI::Range(0, 1000));
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
}

Result<MosaicOptions> Options(const CommonMosaicArgs& a, bool flat = false) {
  MosaicOptions o;
  o.scale = a.scale;
  o.tile_size = a.tile_size;
  o.band_height_px = a.band_height;
  o.threads = a.threads > 0 ? a.threads : HardwareThreads();
  if (flat) {
    o.write_page = false;
  } else {
    auto viewer = FindViewerDir();
    if (!viewer.ok()) return viewer.error();
    o.viewer_dir = *viewer;
  }
  std::string why;
  if (!o.IsValid(&why)) return Error{"mosaic: " + why};
  return o;
}

// One line on the photometric fit: how much it explains, and its range.
void PrintPhotometry(const Photometry& p) {
  double g0 = 1e300, g1 = -1e300, o0 = 1e300, o1 = -1e300;
  size_t estimated = 0;
  for (const auto& f : p.frames) {
    if (!f.estimated) continue;
    ++estimated;
    g0 = std::min(g0, f.gain), g1 = std::max(g1, f.gain), o0 = std::min(o0, f.offset), o1 = std::max(o1, f.offset);
  }
  if (estimated == 0) {
    std::printf("photometry: no overlap samples; grey levels as recorded\n");
    return;
  }
  if (p.identity_kept) {
    std::printf("photometry: %zu frames, %zu pairs; the fit left the overlap residual at %.1f of %.1f levels: "
                "the fit explains them no better than the raw grey levels, which are kept\n",
                estimated, p.pairs, p.residual_after, p.residual_before);
    return;
  }
  std::printf("photometry: %zu frames, %zu pairs, %zu samples; overlap residual %.1f -> %.1f levels; gain %.3f..%.3f, "
              "offset %.1f..%.1f, vignetting %.3f at the corners\n",
              estimated, p.pairs, p.samples, p.residual_before, p.residual_after, g0, g1, o0, o1, p.k1 + p.k2);
}

void PrintSummary(const MosaicReport& r, const std::string& out) {
  for (const auto& l : r.layers)
    std::printf("%s/%s.dzi: %d x %d px, %zu frames\n", out.c_str(), l.name.c_str(), l.width, l.height, l.frames);
  std::printf("%s/index.html (view: combwatch serve %s), %.1f s\n", out.c_str(), out.c_str(), r.seconds);
}

// The poses of a pose file (truth.csv columns) for the frames of `scan`,
// nullopt where it has none. Its bad rows go to `issues`, and with
// `report_missing` also how many frames it leaves out.
Result<std::vector<std::optional<Affine2>>> FramePoses(const Scan& scan, const fs::path& file, bool report_missing,
                                                       std::vector<ScanIssue>* issues) {
  auto table = ReadPoseCsv(file);
  if (!table.ok()) return table.error();
  issues->insert(issues->end(), table->issues.begin(), table->issues.end());
  std::vector<std::optional<Affine2>> poses;
  size_t missing = 0;
  for (const auto& frame : scan.frames) {
    const size_t i = size_t(frame.index);
    poses.push_back(i < table->poses.size() ? table->poses[i] : std::nullopt);
    if (!poses.back()) ++missing;
  }
  if (report_missing && missing > 0)
    issues->push_back({file.string(), 0, std::to_string(missing) + " frames of the scan have no pose here; left out"});
  return poses;
}

// ---------------------------------------------------------------------------

struct MosaicArgs : CommonMosaicArgs {
  std::string scan, poses, label = "optimised";
  std::string layers = "plain,seamless,beefree,views";
  std::string layer, png;
  bool odometry = false;
};

void BindMosaic(CLI::App& c, MosaicArgs& a) {
  c.add_option("scan", a.scan, "Scan directory (combwatch-scan/1)")->required();
  c.add_option("--poses", a.poses, "Pose file in the truth.csv columns (index,a,b,tx,c,d,ty): layer 'mosaic'");
  c.add_option("--label", a.label, "Label of the --poses layer in the page")->capture_default_str();
  c.add_flag("--odometry", a.odometry, "Add the odometry-only layer 'odometry' (poses from the gantry positions)");
  c.add_option("--layers", a.layers,
               "Layers of the --poses set in the Deep Zoom output: plain (named 'mosaic'), seamless, beefree, views, "
               "plain-heat, beefree-heat")
      ->capture_default_str();
  c.add_option("--layer", a.layer, "With --png: the one layer to write (plain, seamless, beefree, views, ...)");
  c.add_option("--png", a.png,
               "Write --layer as one 8-bit PNG at full resolution (+ FILE.json: origin and pixel size) instead of "
               "the Deep Zoom folder");
  BindCommon(c, a);
}

int RunMosaic(const MosaicArgs& a) {
  if (a.poses.empty() && !a.odometry) {
    std::fprintf(stderr, "combwatch: mosaic needs --poses FILE, --odometry or both (see --help)\n");
    return kExitUsage;
  }
  if (a.png.empty() == a.out.empty()) {
    std::fprintf(stderr, "combwatch: mosaic needs one of --out DIR (Deep Zoom) or --png FILE (one layer)\n");
    return kExitUsage;
  }
  if (!a.png.empty() && a.layer.empty()) {
    std::fprintf(stderr, "combwatch: --png needs --layer (plain, seamless, beefree, views, ...)\n");
    return kExitUsage;
  }
  auto blends = ParseMosaicBlends(a.png.empty() ? a.layers : a.layer);
  if (!blends.ok()) return Fail(blends.error().message);
  if (!a.png.empty() && blends->size() != 1) return Fail("--layer takes one layer");
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  auto options = Options(a, !a.png.empty());
  if (!options.ok()) return Fail(options.error().message);
  std::vector<ScanIssue> issues = scan->issues;
  std::vector<std::optional<Affine2>> poses;
  if (!a.poses.empty()) {
    auto read = FramePoses(*scan, a.poses, /*report_missing=*/true, &issues);
    if (!read.ok()) return Fail(read.error().message);
    poses = std::move(*read);
  }
  std::vector<std::optional<Affine2>> odometry;
  if (a.odometry) {
    for (size_t k = 0; k < scan->frames.size(); ++k) {
      const auto t = scan->OdometryPx(k);
      odometry.push_back(t ? std::optional<Affine2>(Affine2::Translation((*t)[0], (*t)[1])) : std::nullopt);
    }
  }
  PhotometryOptions photometry;
  photometry.threads = options->threads;
  std::vector<MosaicLayer> layers;
  if (!a.poses.empty()) {
    std::shared_ptr<const Photometry> model;
    auto set = PoseSetLayers(*scan, poses, *blends, "mosaic", a.label, photometry, &issues, &model, a.composite_views);
    if (!set.ok()) return Fail(set.error().message);
    layers = std::move(*set);
    if (model && !a.quiet) PrintPhotometry(*model);
  }
  if (a.odometry) {
    // Alone, the odometry set takes the chosen blends; beside --poses, it is the plain comparison layer.
    const std::vector<MosaicBlend> odometry_blends =
        a.poses.empty() ? *blends : std::vector<MosaicBlend>{MosaicBlend::kPlain};
    auto set = PoseSetLayers(*scan, odometry, odometry_blends, "odometry", "odometry only", photometry, &issues, nullptr,
                             a.composite_views);
    if (!set.ok()) return Fail(set.error().message);
    for (auto& layer : *set)
        if (layer.blend != MosaicBlend::kPlain) layer.name = "odometry-" + layer.name;
    layers.insert(layers.end(), set->begin(), set->end());
  }
  if (!a.png.empty()) {
    auto flat = WriteMosaicPng(*scan, layers.front(), *options, a.png);
    if (!flat.ok()) return Fail(flat.error().message);
    issues.insert(issues.end(), flat->issues.begin(), flat->issues.end());
    PrintIssues(issues);
    if (!a.quiet)
      std::printf("%s: %s, %d x %d px, %zu frames; origin (%.3f, %.3f) world px, %.4g world px per pixel\n",
                  a.png.c_str(), NameOf(layers.front().blend), flat->width, flat->height, flat->frames,
                  flat->origin_x, flat->origin_y, flat->pixel_size);
    return issues.empty() ? 0 : kExitInputDefects;
  }
  ProgressBar bar("mosaic", a.quiet);
  auto report = WriteMosaic(*scan, layers, *options, a.out, [&](size_t d, size_t t) { bar(d, t); });
  if (!report.ok()) return Fail(report.error().message);
  issues.insert(issues.end(), report->issues.begin(), report->issues.end());
  PrintIssues(issues);
  if (!a.quiet) PrintSummary(*report, a.out);
  return issues.empty() ? 0 : kExitInputDefects;
}

// ---------------------------------------------------------------------------

struct BenchMosaicArgs : CommonMosaicArgs {
  std::string scan;
  std::string grid = "20x450";
  std::string layer = "plain";
  double step_x = 48, step_y = 864;
};

void BindBenchMosaic(CLI::App& c, BenchMosaicArgs& a) {
  c.add_option("scan", a.scan, "Scan whose frames are reused (cyclically) under the synthetic poses")->required();
  c.add_option("--grid", a.grid, "ROWSxCOLS of synthetic frames, a serpentine")->capture_default_str();
  c.add_option("--step-x", a.step_x, "World px between frames of a row")->capture_default_str();
  c.add_option("--step-y", a.step_y, "World px between rows")->capture_default_str();
  c.add_option("--layer", a.layer, "The layer to time: plain, seamless (photometry included), beefree, views")
      ->capture_default_str();
  BindCommon(c, a);
}

// Peak resident set of this process (VmHWM), MB; -1 when unknown.
double PeakRssMb() {
  std::ifstream in("/proc/self/status");
  std::string line;
  while (std::getline(in, line)) {
    long kb = 0;
    if (std::sscanf(line.c_str(), "VmHWM: %ld kB", &kb) == 1) return kb / 1024.0;
  }
  return -1;
}

int RunBenchMosaic(const BenchMosaicArgs& a) {
  int rows = 0, cols = 0;
  if (std::sscanf(a.grid.c_str(), "%dx%d", &rows, &cols) != 2 || rows < 1 || cols < 1 || rows * int64_t(cols) > 1000000)
    return Fail("--grid: '" + a.grid + "' is not ROWSxCOLS (at most 1000000 frames)");
  auto options = Options(a);
  if (!options.ok()) return Fail(options.error().message);
  auto loaded = LoadScan(a.scan);
  if (!loaded.ok()) return Fail(loaded.error().message);
  if (loaded->frames.empty()) return Fail(a.scan + ": no frames");
  Scan scan = *loaded;  // frames only: the renderer reads nothing else
  const std::vector<FrameEntry> source = loaded->frames;
  scan.frames.clear();
  if (a.out.empty()) {
    std::fprintf(stderr, "combwatch: bench-mosaic needs --out DIR\n");
    return kExitUsage;
  }
  auto blend = ParseMosaicBlends(a.layer);
  if (!blend.ok()) return Fail("--layer: " + blend.error().message);
  if (blend->size() != 1) return Fail("--layer takes one layer");
  std::vector<std::optional<Affine2>> poses;
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      FrameEntry e = source[scan.frames.size() % source.size()];
      e.index = int(scan.frames.size());
      scan.frames.push_back(e);
      const int column = r % 2 == 0 ? c : cols - 1 - c;  // serpentine, like the gantry
      poses.push_back(Affine2::Translation(column * a.step_x, r * a.step_y));
    }
  }
  PhotometryOptions photometry;
  photometry.threads = options->threads;
  std::vector<ScanIssue> issues;
  auto layers = PoseSetLayers(scan, poses, *blend, "mosaic", "synthetic " + a.grid, photometry, &issues, nullptr,
                              a.composite_views);
  if (!layers.ok()) return Fail(layers.error().message);
  PrintIssues(issues);
  ProgressBar bar("mosaic", a.quiet);
  auto report = WriteMosaic(scan, *layers, *options, a.out, [&](size_t d, size_t t) { bar(d, t); });
  if (!report.ok()) return Fail(report.error().message);
  PrintIssues(report->issues);
  const auto& l = report->layers.front();
  std::printf("bench-mosaic: %zu frames of %dx%d -> %d x %d px, band %d rows, %d threads: %.1f s, peak RSS %.0f MB\n",
              scan.frames.size(), scan.meta.width, scan.meta.height, l.width, l.height, options->band_height_px,
              options->threads, report->seconds, PeakRssMb());
  return report->issues.empty() ? 0 : kExitInputDefects;
}

// ---------------------------------------------------------------------------

struct FuseArgs : CommonMosaicArgs {
  std::vector<std::string> maps, scans;
  std::string layer = "fused", png;
};

void BindFuse(CLI::App& c, FuseArgs& a) {
  c.add_option("maps", a.maps, "Map folders of one comb (combwatch map --out), the first is the reference")
      ->required()
      ->expected(2, 1 << 20);
  c.add_option("--scan", a.scans,
               "Scan directory of each map, in the maps' order (default: the scan_dir in each map's report.json)");
  c.add_option("--png", a.png,
               "Write --layer as one 8-bit PNG (+ FILE.json, and FILE.fuse.json: the registration) instead of the "
               "Deep Zoom folder");
  c.add_option("--layer", a.layer, "With --png: fused, fused-views, fused-heat (the bee share it shows)")
      ->capture_default_str();
  BindCommon(c, a);
}

nlohmann::json FusedScanJson(const FusedScan& f) {
  const auto t = f.to_first.ToArray();
  const AffineParts parts = Decompose(f.to_first);
  return {{"map", f.name},
          {"registered", f.registered},
          {"failure", f.failure},
          {"to_first", {t[0], t[1], t[2], t[3], t[4], t[5]}},
          {"offset_px", {f.to_first.tx, f.to_first.ty}},
          {"rotation_deg", parts.rotation_rad * 180 / M_PI},
          {"scale", {parts.scale_x, parts.scale_y}},
          {"register_scale", f.register_scale},
          {"phase_shift_px", {f.phase_shift_px[0], f.phase_shift_px[1]}},
          {"phase_response", f.phase_response},
          {"iterations", f.iterations},
          {"e_grad", f.e_grad},
          {"predicted_error_px", f.predicted_error_px},
          {"overlap_share", f.overlap_share},
          {"grey", {{"matched", f.grey_matched}, {"gain", f.grey_gain}, {"offset", f.grey_offset}}},
          {"residual_grey", f.residual_grey},
          {"residual_grey_frames", f.residual_grey_frames}};
}

int RunFuse(const FuseArgs& a) {
  if (a.png.empty() == a.out.empty()) {
    std::fprintf(stderr, "combwatch: fuse needs one of --out DIR (Deep Zoom) or --png FILE (one layer)\n");
    return kExitUsage;
  }
  if (!a.scans.empty() && a.scans.size() != a.maps.size()) return Fail("--scan must be given once per map, or never");
  auto options = Options(a, !a.png.empty());
  if (!options.ok()) return Fail(options.error().message);
  std::vector<FuseInput> inputs;
  std::vector<ScanIssue> issues;
  for (size_t m = 0; m < a.maps.size(); ++m) {
    const fs::path map = a.maps[m];
    std::string scan_dir = a.scans.empty() ? std::string() : a.scans[m];
    if (scan_dir.empty()) {
      auto report = ReadJsonFile(map / "report.json");
      if (!report.ok()) return Fail(report.error().message);
      if (!report->contains("scan_dir") || !(*report)["scan_dir"].is_string())
        return Fail((map / "report.json").string() + ": no scan_dir (an older map); give --scan for each map");
      scan_dir = (*report)["scan_dir"].get<std::string>();
    }
    auto scan = LoadScan(scan_dir);
    if (!scan.ok()) return Fail(scan.error().message);
    auto poses = FramePoses(*scan, map / "poses.csv", /*report_missing=*/false, &issues);
    if (!poses.ok()) return Fail(poses.error().message);
    FuseInput in;
    in.name = map.string();
    in.poses = std::move(*poses);
    in.scan = std::make_shared<const Scan>(std::move(*scan));
    inputs.push_back(std::move(in));
  }
  FuseOptions fo;
  fo.threads = options->threads;
  fo.composite_views = a.composite_views;
  auto fused = FuseMaps(inputs, fo, &issues);
  if (!fused.ok()) return Fail(fused.error().message);
  size_t failed = 0;
  for (const auto& f : fused->scans) {
    if (!f.registered) {
      ++failed;
      std::fprintf(stderr, "combwatch: %s: not fused: %s\n", f.name.c_str(), f.failure.c_str());
    } else if (!a.quiet) {
      std::printf("%s: offset (%.2f, %.2f) px, scale %.5f, predicted error %.2f px, grey residual %.1f levels\n",
                  f.name.c_str(), f.to_first.tx, f.to_first.ty, 0.5 * (Decompose(f.to_first).scale_x +
                  Decompose(f.to_first).scale_y), f.predicted_error_px, f.residual_grey);
    }
  }
  const Scan& first = *inputs.front().scan;
  nlohmann::json j = {{"format", "combwatch-fuse/1"}, {"maps", nlohmann::json::array()}};
  for (const auto& f : fused->scans) j["maps"].push_back(FusedScanJson(f));
  if (!a.png.empty()) {
    const std::map<std::string, MosaicBlend> layers = {
        {"fused", MosaicBlend::kBeeFree}, {"fused-views", MosaicBlend::kViews}, {"fused-heat", MosaicBlend::kBeeFreeHeat}};
    const auto it = layers.find(a.layer);
    if (it == layers.end()) return Fail("--layer must be fused, fused-views or fused-heat");
    auto flat = WriteMosaicPng(first, FusedLayer(*fused, it->second, a.layer, a.layer), *options, a.png);
    if (!flat.ok()) return Fail(flat.error().message);
    // The registration beside the picture: FILE.fuse.json, fuse.json's content.
    if (Status st = WriteFileAtomically(a.png + ".fuse.json", j.dump(1) + "\n"); !st.ok()) return Fail(st.error().message);
    issues.insert(issues.end(), flat->issues.begin(), flat->issues.end());
    PrintIssues(issues);
    if (!a.quiet)
      std::printf("%s: %s of %zu maps, %d x %d px, %zu frames\n", a.png.c_str(), a.layer.c_str(),
                  fused->parts.size(), flat->width, flat->height, flat->frames);
    return issues.empty() && failed == 0 ? 0 : kExitInputDefects;
  }
  std::vector<MosaicLayer> layers = {FusedLayer(*fused, MosaicBlend::kBeeFree, "fused", "fused bee-free"),
                                     FusedLayer(*fused, MosaicBlend::kViews, "fused-views", "fused bee-free views")};
  // The first scan alone, as its own map would draw it (every frame for plain, its own composite views).
  PhotometryOptions po;
  po.threads = options->threads;
  auto alone = PoseSetLayers(first, inputs.front().poses,
                             {MosaicBlend::kBeeFree, MosaicBlend::kSeamless, MosaicBlend::kPlain}, "mosaic",
                             "plain, first scan only", po, &issues, nullptr, a.composite_views);
  if (!alone.ok()) return Fail(alone.error().message);
  for (auto& layer : *alone) {
    if (layer.blend == MosaicBlend::kBeeFree) layer.label = "bee-free, first scan only";
    if (layer.blend == MosaicBlend::kSeamless) layer.label = "seamless, first scan only";
    layers.push_back(std::move(layer));
  }
  ProgressBar bar("fuse", a.quiet);
  auto report = WriteMosaic(first, layers, *options, a.out, [&](size_t d, size_t t) { bar(d, t); });
  if (!report.ok()) return Fail(report.error().message);
  issues.insert(issues.end(), report->issues.begin(), report->issues.end());
  std::string poses = "map,index,a,b,tx,c,d,ty\n";
  for (size_t m = 0; m < fused->scans.size(); ++m) {
    if (!fused->scans[m].registered) continue;
    const FuseInput& in = inputs[m];
    for (size_t k = 0; k < in.scan->frames.size(); ++k) {
      if (!in.poses[k]) continue;
      const auto t = (fused->scans[m].to_first * *in.poses[k]).ToArray();
      char row[320];
      std::snprintf(row, sizeof row, "%zu,%d,%.9g,%.9g,%.9g,%.9g,%.9g,%.9g\n", m, in.scan->frames[k].index, t[0],
                    t[1], t[2], t[3], t[4], t[5]);
      poses += row;
    }
  }
  for (const auto& [name, text] : {std::pair<const char*, std::string>{"fuse.json", j.dump(1) + "\n"},
                                   {"fused_poses.csv", poses}}) {
    Status st = WriteFileAtomically(fs::path(a.out) / name, text);
    if (!st.ok()) return Fail(st.error().message);
  }
  PrintIssues(issues);
  if (!a.quiet) PrintSummary(*report, a.out);
  return issues.empty() && failed == 0 ? 0 : kExitInputDefects;
}

}  // namespace

void AddMosaicCommands(CLI::App& app, Subcommands& out) {
  Register<MosaicArgs>(app, out, "mosaic",
                       "Write the Deep Zoom mosaic (+ preview.png, index.html) of a scan under a pose file and/or "
                       "odometry",
                       BindMosaic, RunMosaic);
  Register<BenchMosaicArgs>(app, out, "bench-mosaic",
                            "Measure the mosaic's time and peak memory on a large synthetic pose set", BindBenchMosaic,
                            RunBenchMosaic);
  Register<FuseArgs>(app, out, "fuse",
                     "Register several maps of one comb to the first and composite their bee-free mosaic",
                     BindFuse, RunFuse);
}

}  // namespace combwatch::cli
