// combwatch mosaic: the Deep Zoom mosaic of a scan under a pose file and/or
// odometry, without the map command's registration (core/mosaic/mosaic.h).
// combwatch bench-mosaic: the renderer's memory and time on a large synthetic
// pose set (a scan's frames reused under a serpentine grid of poses).
#include <cstdio>
#include <fstream>
#include <string>

#include "core/mosaic/mosaic.h"
#include "daemon/cli/cli_common.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

struct CommonMosaicArgs {
  std::string out;
  double scale = 1.0;
  int tile_size = 254;
  int band_height = 2048;
  int threads = 0;
  bool quiet = false;
};

void BindCommon(CLI::App& c, CommonMosaicArgs& a) {
  c.add_option("--out", a.out, "Folder to write the mosaic into (created; existing mosaic files are replaced)")
      ->required();
  c.add_option("--scale", a.scale, "Output px per frame px, (0, 1]")->capture_default_str();
  c.add_option("--tile-size", a.tile_size, "Deep Zoom tile size")->capture_default_str();
  c.add_option("--band-height", a.band_height, "Output rows rendered at once (bounds the memory)")
      ->capture_default_str();
  c.add_option("--threads", a.threads, "Frames decoded in parallel (default: all cores)");
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
}

Result<MosaicOptions> Options(const CommonMosaicArgs& a) {
  MosaicOptions o;
  o.scale = a.scale;
  o.tile_size = a.tile_size;
  o.band_height_px = a.band_height;
  o.threads = a.threads > 0 ? a.threads : HardwareThreads();
  auto viewer = FindViewerDir();
  if (!viewer.ok()) return viewer.error();
  o.viewer_dir = *viewer;
  std::string why;
  if (!o.IsValid(&why)) return Error{"mosaic: " + why};
  return o;
}

void PrintSummary(const MosaicReport& r, const std::string& out) {
  for (const auto& l : r.layers)
    std::printf("%s/%s.dzi: %d x %d px, %zu frames\n", out.c_str(), l.name.c_str(), l.width, l.height, l.frames);
  std::printf("%s/index.html (view: combwatch serve %s), %.1f s\n", out.c_str(), out.c_str(), r.seconds);
}

// ---------------------------------------------------------------------------

struct MosaicArgs : CommonMosaicArgs {
  std::string scan, poses, label = "optimised";
  bool odometry = false;
};

void BindMosaic(CLI::App& c, MosaicArgs& a) {
  c.add_option("scan", a.scan, "Scan directory (combwatch-scan/1)")->required();
  c.add_option("--poses", a.poses, "Pose file in the truth.csv columns (index,a,b,tx,c,d,ty): layer 'mosaic'");
  c.add_option("--label", a.label, "Label of the --poses layer in the page")->capture_default_str();
  c.add_flag("--odometry", a.odometry, "Add the odometry-only layer 'odometry' (poses from the gantry positions)");
  BindCommon(c, a);
}

int RunMosaic(const MosaicArgs& a) {
  if (a.poses.empty() && !a.odometry) {
    std::fprintf(stderr, "combwatch: mosaic needs --poses FILE, --odometry or both (see --help)\n");
    return kExitUsage;
  }
  auto options = Options(a);
  if (!options.ok()) return Fail(options.error().message);
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  std::vector<ScanIssue> issues = scan->issues;
  std::vector<MosaicLayer> layers;
  if (!a.poses.empty()) {
    auto table = ReadPoseCsv(a.poses);
    if (!table.ok()) return Fail(table.error().message);
    issues.insert(issues.end(), table->issues.begin(), table->issues.end());
    MosaicLayer layer{"mosaic", a.label, {}};
    size_t missing = 0;
    for (const auto& frame : scan->frames) {
      const size_t i = size_t(frame.index);
      layer.poses.push_back(i < table->poses.size() ? table->poses[i] : std::nullopt);
      if (!layer.poses.back()) ++missing;
    }
    if (missing > 0)
      issues.push_back({a.poses, 0, std::to_string(missing) + " frames of the scan have no pose here; left out"});
    layers.push_back(std::move(layer));
  }
  if (a.odometry) {
    MosaicLayer layer{"odometry", "odometry only", {}};
    for (size_t k = 0; k < scan->frames.size(); ++k) {
      const auto t = scan->OdometryPx(k);
      layer.poses.push_back(t ? std::optional<Affine2>(Affine2::Translation((*t)[0], (*t)[1])) : std::nullopt);
    }
    layers.push_back(std::move(layer));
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
  double step_x = 48, step_y = 864;
};

void BindBenchMosaic(CLI::App& c, BenchMosaicArgs& a) {
  c.add_option("scan", a.scan, "Scan whose frames are reused (cyclically) under the synthetic poses")->required();
  c.add_option("--grid", a.grid, "ROWSxCOLS of synthetic frames, a serpentine")->capture_default_str();
  c.add_option("--step-x", a.step_x, "World px between frames of a row")->capture_default_str();
  c.add_option("--step-y", a.step_y, "World px between rows")->capture_default_str();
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
  MosaicLayer layer{"mosaic", "synthetic " + a.grid, {}};
  for (int r = 0; r < rows; ++r) {
    for (int c = 0; c < cols; ++c) {
      FrameEntry e = source[scan.frames.size() % source.size()];
      e.index = int(scan.frames.size());
      scan.frames.push_back(e);
      const int column = r % 2 == 0 ? c : cols - 1 - c;  // serpentine, like the gantry
      layer.poses.push_back(Affine2::Translation(column * a.step_x, r * a.step_y));
    }
  }
  ProgressBar bar("mosaic", a.quiet);
  auto report = WriteMosaic(scan, {layer}, *options, a.out, [&](size_t d, size_t t) { bar(d, t); });
  if (!report.ok()) return Fail(report.error().message);
  PrintIssues(report->issues);
  const auto& l = report->layers.front();
  std::printf("bench-mosaic: %zu frames of %dx%d -> %d x %d px, band %d rows, %d threads: %.1f s, peak RSS %.0f MB\n",
              scan.frames.size(), scan.meta.width, scan.meta.height, l.width, l.height, options->band_height_px,
              options->threads, report->seconds, PeakRssMb());
  return report->issues.empty() ? 0 : kExitInputDefects;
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
}

}  // namespace combwatch::cli
