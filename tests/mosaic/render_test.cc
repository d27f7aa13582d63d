// The mosaic renderer: frames land where their poses say, later frames on
// top, bands do not show, unreadable frames are reported and left out; and
// WriteMosaic's files: the Deep Zoom pyramid, preview.png, index.html.
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <opencv2/imgcodecs.hpp>

#include "core/mosaic/mosaic.h"
#include "core/mosaic/page.h"
#include "core/mosaic/render.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

constexpr int kW = 64, kH = 48;

// A scan of `images` (written as PNG) without positions: the renderer needs
// only the frames and their files.
Scan MakeScan(const fs::path& dir, const std::vector<cv::Mat>& images) {
  Scan scan;
  scan.dir = dir;
  scan.meta.scan_id = "render-test";
  scan.meta.width = kW;
  scan.meta.height = kH;
  fs::create_directories(dir / "frames");
  for (size_t i = 0; i < images.size(); ++i) {
    FrameEntry e;
    e.index = int(i);
    e.timestamp_ns = int64_t(i) * 1000;
    e.file = "frame_" + std::to_string(i) + ".png";
    if (!images[i].empty()) cv::imwrite((dir / "frames" / e.file).string(), images[i]);
    scan.frames.push_back(e);
  }
  return scan;
}

cv::Mat RandomImage(uint32_t seed, int depth = CV_8U) {
  cv::Mat m(kH, kW, depth);
  cv::theRNG().state = seed;
  cv::randu(m, 0, depth == CV_8U ? 256 : 65536);
  return m;
}

cv::Mat Constant(int value) { return cv::Mat(kH, kW, CV_8UC1, cv::Scalar(value)); }

// The whole canvas of one layer, assembled from the bands.
MosaicLayer Layer(const std::string& name, const std::string& label, std::vector<std::optional<Affine2>> poses) {
  MosaicLayer layer;
  layer.name = name;
  layer.label = label;
  layer.poses = std::move(poses);
  return layer;
}

cv::Mat Render(const Scan& scan, const MosaicLayer& layer, const MosaicOptions& o, MosaicCanvas* canvas_out = nullptr,
               LayerRender* render_out = nullptr) {
  auto canvas = PlanCanvas(scan, {layer}, o);
  EXPECT_TRUE(canvas.ok()) << canvas.error().message;
  cv::Mat full(canvas->height, canvas->width, CV_8UC1, cv::Scalar(255));
  int next_row = 0;
  auto render = RenderLayer(scan, layer, *canvas, o, [&](int y, const cv::Mat& band) -> Status {
    EXPECT_EQ(y, next_row);
    EXPECT_EQ(band.cols, canvas->width);
    band.copyTo(full.rowRange(y, y + band.rows));
    next_row = y + band.rows;
    return Status::Ok();
  });
  EXPECT_TRUE(render.ok()) << render.error().message;
  EXPECT_EQ(next_row, canvas->height);
  if (canvas_out) *canvas_out = *canvas;
  if (render_out) *render_out = *render;
  return full;
}

MosaicOptions NoPage() {
  MosaicOptions o;
  o.write_page = false;
  o.background = 7;
  return o;
}

TEST(MosaicRender, FrameAtKnownPoseLandsOnItsPixels) {
  const auto dir = testing::TempDir("mosaic-pose");
  const cv::Mat a = RandomImage(1), b = RandomImage(2);
  const Scan scan = MakeScan(dir, {a, b});
  // Frame 1 sits 100 px right, 30 px down of frame 0; the canvas starts at frame 0.
  const MosaicLayer layer = Layer("mosaic", "", {Affine2::Translation(-20, 5), Affine2::Translation(80, 35)});
  MosaicCanvas canvas;
  LayerRender render;
  const cv::Mat m = Render(scan, layer, NoPage(), &canvas, &render);
  EXPECT_DOUBLE_EQ(canvas.origin_x, -20);
  EXPECT_DOUBLE_EQ(canvas.origin_y, 5);
  ASSERT_EQ(m.cols, 100 + kW);
  ASSERT_EQ(m.rows, 30 + kH);
  EXPECT_EQ(render.frames_drawn, 2u);
  EXPECT_TRUE(render.issues.empty());
  // Integer translations at scale 1: a copy, pixel for pixel, to the edges.
  EXPECT_EQ(cv::norm(m(cv::Rect(0, 0, kW, kH)), a, cv::NORM_INF), 0);
  EXPECT_EQ(cv::norm(m(cv::Rect(100, 30, kW, kH)), b, cv::NORM_INF), 0);
  // Uncovered canvas is the background, right up to the frames' edges.
  EXPECT_EQ(m.at<uchar>(kH, 0), 7);
  EXPECT_EQ(m.at<uchar>(0, kW), 7);
  EXPECT_EQ(m.at<uchar>(29, 99 + kW), 7);
  EXPECT_EQ(m.at<uchar>(30 + kH - 1, 99), 7);
}

TEST(MosaicRender, RotatedPoseMapsEachPixel) {
  const auto dir = testing::TempDir("mosaic-rot");
  const cv::Mat a = RandomImage(3);
  const Scan scan = MakeScan(dir, {a});
  // 90 degrees: frame pixel (u, v) -> world (-v + 10, u + 20).
  const MosaicLayer layer = Layer("mosaic", "", {Affine2{0, -1, 10, 1, 0, 20}});
  MosaicCanvas canvas;
  const cv::Mat m = Render(scan, layer, NoPage(), &canvas);
  ASSERT_EQ(m.cols, kH);
  ASSERT_EQ(m.rows, kW);
  int wrong = 0;
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u)
      wrong += m.at<uchar>(int(u + 20 - canvas.origin_y), int(-v + 10 - canvas.origin_x)) != a.at<uchar>(v, u);
  EXPECT_EQ(wrong, 0);
}

TEST(MosaicRender, SubpixelPoseInterpolates) {
  const auto dir = testing::TempDir("mosaic-sub");
  cv::Mat a(kH, kW, CV_8UC1);
  for (int v = 0; v < kH; ++v)
    for (int u = 0; u < kW; ++u) a.at<uchar>(v, u) = uchar(3 * u);  // a ramp along u
  const Scan scan = MakeScan(dir, {Constant(0), a});
  // Frame 1 half a pixel right of an integer position: output x sees u = x - 10.5.
  const MosaicLayer layer = Layer("mosaic", "", {Affine2::Translation(0, 0), Affine2::Translation(10.5, 0)});
  const cv::Mat m = Render(scan, layer, NoPage());
  for (int x = 12; x < 10 + kW - 2; ++x) EXPECT_NEAR(m.at<uchar>(20, x), 3 * (x - 10.5), 1.0) << x;
}

TEST(MosaicRender, LaterFramesOnTop) {
  const auto dir = testing::TempDir("mosaic-order");
  const Scan scan = MakeScan(dir, {Constant(50), Constant(200), Constant(120)});
  // 0 and 1 overlap by half a frame; 2 lies under both, drawn last.
  const MosaicLayer layer = Layer("mosaic", "", {Affine2::Translation(0, 0), Affine2::Translation(32, 0),
                                         Affine2::Translation(16, 10)});
  const cv::Mat m = Render(scan, layer, NoPage());
  EXPECT_EQ(m.at<uchar>(5, 40), 200);   // 1 over 0
  EXPECT_EQ(m.at<uchar>(5, 5), 50);     // only 0
  EXPECT_EQ(m.at<uchar>(30, 40), 120);  // 2 over 0 and 1
  EXPECT_EQ(m.at<uchar>(30, 5), 50);    // left of 2
}

TEST(MosaicRender, BandsDoNotShow) {
  const auto dir = testing::TempDir("mosaic-bands");
  std::vector<cv::Mat> images;
  MosaicLayer layer = Layer("mosaic", "", {});
  for (int i = 0; i < 12; ++i) {
    images.push_back(RandomImage(10 + i));
    layer.poses.push_back(Affine2{1.0, 0.01 * (i % 3), 37.25 * (i % 4), -0.01, 1.0, 29.5 * (i / 4)});
  }
  const Scan scan = MakeScan(dir, images);
  MosaicOptions one_band = NoPage(), bands = NoPage();
  bands.band_height_px = 16;  // every frame (48 rows) spans 3 or 4 bands
  bands.threads = 3;
  const cv::Mat whole = Render(scan, layer, one_band);
  const cv::Mat banded = Render(scan, layer, bands);
  ASSERT_EQ(whole.size(), banded.size());
  EXPECT_EQ(cv::norm(whole, banded, cv::NORM_INF), 0);
  EXPECT_GE(CountLayerDraws(scan, layer, *PlanCanvas(scan, {layer}, bands), bands), 12u * 3);
}

TEST(MosaicRender, ScaleShrinksAndSixteenBitIsShown) {
  const auto dir = testing::TempDir("mosaic-scale");
  const Scan scan = MakeScan(dir, {cv::Mat(kH, kW, CV_16UC1, cv::Scalar(257 * 90)), Constant(180)});
  const MosaicLayer layer = Layer("mosaic", "", {Affine2::Translation(0, 0), Affine2::Translation(128, 0)});
  MosaicOptions o = NoPage();
  o.scale = 0.25;
  const cv::Mat m = Render(scan, layer, o);
  EXPECT_EQ(m.cols, 1 + (128 + kW - 1) / 4);
  EXPECT_EQ(m.rows, 1 + (kH - 1) / 4);
  EXPECT_NEAR(m.at<uchar>(5, 8), 90, 1);
  EXPECT_NEAR(m.at<uchar>(5, 32 + 8), 180, 1);
  EXPECT_EQ(m.at<uchar>(5, 24), 7);  // between the frames
}

TEST(MosaicRender, UnreadableFramesAreReportedAndLeftOut) {
  const auto dir = testing::TempDir("mosaic-missing");
  Scan scan = MakeScan(dir, {Constant(10), cv::Mat(), Constant(30), Constant(40)});
  std::ofstream(dir / "frames" / "frame_2.png", std::ios::trunc) << "not a png";
  MosaicLayer layer = Layer("mosaic", "", {});
  for (int i = 0; i < 4; ++i) layer.poses.push_back(Affine2::Translation(100 * i, 0));
  layer.poses[3] = Affine2{0, 0, 300, 0, 0, 0};  // singular
  MosaicOptions o = NoPage();
  o.band_height_px = 16;  // each bad frame meets three bands, and is reported once
  LayerRender render;
  const cv::Mat m = Render(scan, layer, o, nullptr, &render);
  EXPECT_EQ(render.frames_drawn, 1u);
  ASSERT_EQ(render.issues.size(), 3u);
  std::string all;
  for (const auto& i : render.issues) all += i.ToString() + "\n";
  EXPECT_NE(all.find("frames/frame_1.png: file does not exist; frame left out"), std::string::npos) << all;
  EXPECT_NE(all.find("frames/frame_2.png: "), std::string::npos) << all;
  EXPECT_NE(all.find("frames/frame_3.png: layer 'mosaic': pose of frame 3 is not finite or singular"),
            std::string::npos) << all;
  EXPECT_EQ(m.at<uchar>(10, 10), 10);
  EXPECT_EQ(m.at<uchar>(10, 110), 7);
  EXPECT_EQ(m.at<uchar>(10, 210), 7);
}

TEST(MosaicRender, RunawayPoseIsAnError) {
  const auto dir = testing::TempDir("mosaic-runaway");
  const Scan scan = MakeScan(dir, {Constant(1), Constant(2)});
  const MosaicLayer layer = Layer("mosaic", "", {Affine2::Translation(0, 0), Affine2::Translation(3e7, 0)});
  auto canvas = PlanCanvas(scan, {layer}, NoPage());
  ASSERT_FALSE(canvas.ok());
  EXPECT_NE(canvas.error().message.find("frame 1 of layer 'mosaic'"), std::string::npos) << canvas.error().message;
  const MosaicLayer none = Layer("mosaic", "", {std::nullopt, std::nullopt});
  EXPECT_FALSE(PlanCanvas(scan, {none}, NoPage()).ok());
}

TEST(MosaicOptions, Validate) {
  std::string why;
  MosaicOptions o;
  EXPECT_FALSE(o.IsValid(&why));  // the page needs the viewer
  EXPECT_NE(why.find("viewer_dir"), std::string::npos);
  o.viewer_dir = "/x";
  EXPECT_TRUE(o.IsValid(&why)) << why;
  for (auto change : std::vector<std::function<void(MosaicOptions&)>>{
           [](MosaicOptions& m) { m.scale = 0; }, [](MosaicOptions& m) { m.scale = 1.5; },
           [](MosaicOptions& m) { m.tile_size = 8; }, [](MosaicOptions& m) { m.tile_overlap = 200; },
           [](MosaicOptions& m) { m.band_height_px = 1; }, [](MosaicOptions& m) { m.threads = 0; },
           [](MosaicOptions& m) { m.background = 300; }, [](MosaicOptions& m) { m.tile_quality = 0; }}) {
    MosaicOptions bad = o;
    change(bad);
    EXPECT_FALSE(bad.IsValid(&why));
  }
}

// A stand-in for the OpenSeadragon build: WriteMosaic copies it as it is.
fs::path FakeViewer(const fs::path& dir) {
  fs::create_directories(dir / "images");
  std::ofstream(dir / "openseadragon.min.js") << "/* viewer */";
  std::ofstream(dir / "images" / "home_rest.png") << "png";
  return dir;
}

std::string ReadAll(const fs::path& p) {
  std::ifstream in(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(in), {});
}

TEST(WriteMosaic, WritesPyramidPreviewAndPage) {
  const auto dir = testing::TempDir("mosaic-write");
  std::vector<cv::Mat> images;
  MosaicLayer optimised = Layer("mosaic", "optimised <map>", {}), odometry = Layer("odometry", "odometry only", {});
  for (int i = 0; i < 6; ++i) {
    images.push_back(Constant(40 * (i + 1)));
    optimised.poses.push_back(Affine2::Translation(50 * i, 0));
    odometry.poses.push_back(Affine2::Translation(50 * i + 3, 2));
  }
  const Scan scan = MakeScan(dir / "scan", images);
  MosaicOptions o;
  o.viewer_dir = FakeViewer(dir / "viewer");
  o.preview_max_px = 100;
  o.tile_size = 64;
  const fs::path out = dir / "out";
  fs::create_directories(out / "mosaic_files" / "stale");  // an earlier run's pyramid is replaced
  std::vector<std::pair<size_t, size_t>> progress;
  auto report = WriteMosaic(scan, {optimised, odometry}, o, out, [&](size_t d, size_t t) { progress.emplace_back(d, t); });
  ASSERT_TRUE(report.ok()) << report.error().message;
  ASSERT_EQ(report->layers.size(), 2u);
  // One canvas for both: the union of the two layers' extents.
  EXPECT_EQ(report->layers[0].width, 250 + 3 + kW);
  EXPECT_EQ(report->layers[0].height, 2 + kH);
  EXPECT_EQ(report->layers[1].width, report->layers[0].width);
  EXPECT_EQ(report->layers[0].frames, 6u);
  EXPECT_TRUE(report->issues.empty());
  ASSERT_FALSE(progress.empty());
  EXPECT_EQ(progress.back().first, progress.back().second);

  for (const char* name : {"mosaic", "odometry"}) {
    const std::string dzi = ReadAll(out / (std::string(name) + ".dzi"));
    EXPECT_NE(dzi.find("Width=\"" + std::to_string(report->layers[0].width) + "\""), std::string::npos) << dzi;
    EXPECT_NE(dzi.find("TileSize=\"64\""), std::string::npos) << dzi;
    EXPECT_NE(dzi.find("Format=\"jpg\""), std::string::npos) << dzi;
  }
  EXPECT_FALSE(fs::exists(out / "mosaic_files" / "stale"));
  EXPECT_FALSE(fs::exists(out / ".mosaic.partial"));
  // Full resolution is the deepest level: ceil(log2(319)) = 9; its first tile holds frame 0 (40).
  const cv::Mat tile = cv::imread((out / "mosaic_files" / "9" / "0_0.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(tile.empty());
  EXPECT_EQ(tile.cols, 64 + 1);  // tile plus the overlap on its right
  EXPECT_NEAR(tile.at<uchar>(20, 20), 40, 3);
  const cv::Mat odo = cv::imread((out / "odometry_files" / "9" / "0_0.jpg").string(), cv::IMREAD_GRAYSCALE);
  ASSERT_FALSE(odo.empty());
  EXPECT_NEAR(odo.at<uchar>(20, 1), 0, 3);  // the odometry layer starts 3 px right: background
  EXPECT_NEAR(odo.at<uchar>(20, 20), 40, 3);

  const cv::Mat preview = cv::imread((out / "preview.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_FALSE(preview.empty());
  EXPECT_EQ(preview.cols, 100);
  EXPECT_EQ(preview.type(), CV_8UC1);

  const std::string html = ReadAll(out / "index.html");
  EXPECT_NE(html.find("openseadragon/openseadragon.min.js"), std::string::npos);
  EXPECT_NE(html.find("\"name\":\"odometry\""), std::string::npos);
  EXPECT_NE(html.find("optimised \\u003cmap>"), std::string::npos);  // no "</" can end the script
  EXPECT_EQ(html.find("optimised <map>"), std::string::npos);
  EXPECT_EQ(ReadAll(out / "openseadragon" / "openseadragon.min.js"), "/* viewer */");
  EXPECT_TRUE(fs::exists(out / "openseadragon" / "images" / "home_rest.png"));
}

TEST(WriteMosaic, BadLayersAndViewerAreErrors) {
  const auto dir = testing::TempDir("mosaic-bad");
  const Scan scan = MakeScan(dir / "scan", {Constant(1)});
  MosaicOptions o;
  o.viewer_dir = dir / "no-viewer";
  const MosaicLayer good = Layer("mosaic", "", {Affine2::Translation(0, 0)});
  auto r = WriteMosaic(scan, {good}, o, dir / "out");
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("openseadragon.min.js"), std::string::npos);
  o.write_page = false;
  EXPECT_FALSE(WriteMosaic(scan, {}, o, dir / "out").ok());
  EXPECT_FALSE(WriteMosaic(scan, {Layer("../x", "", {Affine2()})}, o, dir / "out").ok());
  EXPECT_FALSE(WriteMosaic(scan, {good, good}, o, dir / "out").ok());
  EXPECT_FALSE(WriteMosaic(scan, {Layer("mosaic", "", {})}, o, dir / "out").ok());
  EXPECT_FALSE(fs::exists(dir / "out" / "mosaic.dzi"));
}

TEST(PoseCsv, ReadsRowsAndReportsBadOnes) {
  const auto dir = testing::TempDir("pose-csv");
  std::ofstream(dir / "poses.csv") << "index,a,b,tx,c,d,ty\n"
                                      "0,1,0,10,0,1,20\n"
                                      "2,1,0,30,0,1,40\n"
                                      "3,1,0,x,0,1,40\n"
                                      "1,1,0,30,0,1,40\n"
                                      "4,1,0,5\n"
                                      "5,1,0,50,0,1,60\r\n";
  auto table = ReadPoseCsv(dir / "poses.csv");
  ASSERT_TRUE(table.ok()) << table.error().message;
  ASSERT_EQ(table->poses.size(), 6u);
  EXPECT_DOUBLE_EQ(table->poses[0]->tx, 10);
  EXPECT_DOUBLE_EQ(table->poses[2]->ty, 40);
  EXPECT_DOUBLE_EQ(table->poses[5]->tx, 50);
  EXPECT_FALSE(table->poses[1]);
  EXPECT_FALSE(table->poses[3]);
  EXPECT_FALSE(table->poses[4]);
  ASSERT_EQ(table->issues.size(), 3u);
  EXPECT_EQ(table->issues[0].ToString(), (dir / "poses.csv").string() + ":4: value \"x\" is not a finite number");
  EXPECT_EQ(table->issues[1].line, 5);
  EXPECT_EQ(table->issues[2].line, 6);

  std::ofstream(dir / "bad.csv") << "i,a,b\n0,1,0\n";
  auto bad = ReadPoseCsv(dir / "bad.csv");
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("bad.csv:1: expected the header"), std::string::npos) << bad.error().message;
  EXPECT_FALSE(ReadPoseCsv(dir / "missing.csv").ok());
}

TEST(MosaicPage, EscapesDataAndListsLayers) {
  PageOptions o;
  o.title = "scan <1> & \"2\"";
  const std::string html = MosaicPageHtml(o, {{"mosaic", "@TITLE@ </script>", 10, 20, 3}});
  EXPECT_NE(html.find("<title>combwatch map: scan &lt;1&gt; &amp; &quot;2&quot;</title>"), std::string::npos);
  EXPECT_EQ(html.find("</script> \""), std::string::npos);
  EXPECT_NE(html.find("@TITLE@ \\u003c/script>"), std::string::npos);  // data is not a placeholder
  EXPECT_NE(html.find("\"width\":10"), std::string::npos);
}

}  // namespace
}  // namespace combwatch
