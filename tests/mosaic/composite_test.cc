// The clear comb: the photometry recovers known gains, offsets and
// vignetting; the seamless layer removes a seam without moving a pixel; the
// bee-free layer keeps comb that only some views show and says where no
// view does; the flat PNG export and its sidecar; `combwatch fuse` on sim
// scans of one comb.
#include <cmath>
#include <fstream>
#include <random>
#include <string>

#include <gtest/gtest.h>
#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/mosaic/mosaic.h"
#include "core/mosaic/photometry.h"
#include "core/mosaic/render.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

constexpr int kW = 96, kH = 72;

// A smooth random comb-like texture, levels about 40..200.
cv::Mat Texture(int w, int h, uint32_t seed) {
  cv::Mat noise(h, w, CV_32F);
  cv::theRNG().state = seed;
  cv::randu(noise, 0, 1);
  cv::Mat fine, coarse;
  cv::GaussianBlur(noise, fine, cv::Size(0, 0), 1.5);
  cv::GaussianBlur(noise, coarse, cv::Size(0, 0), 6);
  cv::Mat t = 110 + 300 * (fine - 0.5) + 1500 * (coarse - 0.5);
  return t;  // CV_32F
}

struct Frames {
  Scan scan;
  std::vector<std::optional<Affine2>> poses;
  cv::Mat world;  // CV_32F comb brightness
};

// Frames of `world` at integer positions (a cols x rows grid, step sx, sy),
// imaged as gain * V(r) * L + offset, and optional per-frame edits.
Frames MakeFrames(const fs::path& dir, int cols, int rows, int sx, int sy, const std::vector<double>& gains,
                  const std::vector<double>& offsets, double k1,
                  const std::function<void(size_t, cv::Mat*, cv::Mat*)>& edit = nullptr) {
  Frames f;
  f.world = Texture((cols - 1) * sx + kW, (rows - 1) * sy + kH, 7);
  f.scan.dir = dir;
  f.scan.meta.scan_id = "composite-test";
  f.scan.meta.width = kW;
  f.scan.meta.height = kH;
  fs::create_directories(dir / "frames");
  bool heat_written = false;
  const double cu = 0.5 * (kW - 1), cv_ = 0.5 * (kH - 1);
  for (int r = 0; r < rows; ++r)
    for (int c = 0; c < cols; ++c) {
      const size_t k = f.scan.frames.size();
      cv::Mat image(kH, kW, CV_8UC1);
      for (int v = 0; v < kH; ++v)
        for (int u = 0; u < kW; ++u) {
          const double r2 = ((u - cu) * (u - cu) + (v - cv_) * (v - cv_)) / (cu * cu + cv_ * cv_);
          const double level = gains[k] * (1 + k1 * r2) * f.world.at<float>(r * sy + v, c * sx + u) + offsets[k];
          image.at<uint8_t>(v, u) = cv::saturate_cast<uint8_t>(level);
        }
      cv::Mat heat;
      if (edit) edit(k, &image, &heat);
      FrameEntry e;
      e.index = int(k);
      e.timestamp_ns = int64_t(k) * 1000;
      e.file = "frame_" + std::to_string(k) + ".png";
      cv::imwrite((dir / "frames" / e.file).string(), image);
      if (!heat.empty()) {
        fs::create_directories(dir / "heatmaps");
        cv::imwrite((dir / "heatmaps" / e.file).string(), heat);
        heat_written = true;
      }
      f.scan.frames.push_back(e);
      f.poses.push_back(Affine2::Translation(c * sx, r * sy));
    }
  f.scan.has_heatmaps = heat_written;
  return f;
}

cv::Mat RenderFlat(const Scan& scan, const MosaicLayer& layer, MosaicCanvas* canvas_out = nullptr) {
  MosaicOptions o;
  o.write_page = false;
  auto canvas = PlanCanvas(scan, {layer}, o);
  EXPECT_TRUE(canvas.ok());
  auto image = RenderImage(scan, layer, *canvas, o);
  EXPECT_TRUE(image.ok());
  if (canvas_out) *canvas_out = *canvas;
  return image.ok() ? *image : cv::Mat();
}

MosaicLayer LayerOf(const Frames& f, MosaicBlend blend, std::shared_ptr<const Photometry> photometry = nullptr) {
  MosaicLayer layer;
  layer.name = NameOf(blend);
  layer.poses = f.poses;
  layer.blend = blend;
  layer.photometry = std::move(photometry);
  return layer;
}

TEST(Photometry, RecoversGainsOffsetsAndVignetting) {
  const auto dir = testing::TempDir("photometry");
  const std::vector<double> gains = {1.0, 1.15, 0.9, 1.05, 0.85, 1.1, 0.95, 1.2, 1.0};
  const std::vector<double> offsets = {0, 8, -6, 3, 10, -4, 0, 5, -8};
  const Frames f = MakeFrames(dir, 3, 3, 40, 30, gains, offsets, -0.2);
  PhotometryOptions o;
  auto p = EstimatePhotometry(f.scan, f.poses, o);
  ASSERT_TRUE(p.ok()) << p.error().message;
  EXPECT_GT(p->pairs, 8u);
  EXPECT_NEAR(p->k1 + p->k2, -0.2, 0.04);  // V at the corners
  // Gains and offsets are known up to one common line: compare with frame 0.
  for (size_t k = 1; k < gains.size(); ++k) {
    EXPECT_NEAR(p->frames[k].gain / p->frames[0].gain, gains[k] / gains[0], 0.03) << k;
    EXPECT_TRUE(p->frames[k].estimated);
  }
  EXPECT_GT(p->residual_before, 4 * p->residual_after);
  EXPECT_LT(p->residual_after, 1.5);
}

TEST(Photometry, ValidatesOptionsAndPoses) {
  const auto dir = testing::TempDir("photometry-bad");
  const Frames f = MakeFrames(dir, 2, 1, 40, 30, {1, 1}, {0, 0}, 0);
  PhotometryOptions o;
  o.samples_per_pair = 1;
  EXPECT_FALSE(EstimatePhotometry(f.scan, f.poses, o).ok());
  EXPECT_FALSE(EstimatePhotometry(f.scan, {f.poses[0]}, PhotometryOptions{}).ok());
}

TEST(Seamless, RemovesTheSeamAndMovesNoPixel) {
  const auto dir = testing::TempDir("seamless");
  // Two frames side by side, the second 30 % brighter: plain shows a step.
  const Frames f = MakeFrames(dir, 2, 1, 48, 0, {1.0, 1.3}, {0, 0}, 0);
  auto p = EstimatePhotometry(f.scan, f.poses, PhotometryOptions{});
  ASSERT_TRUE(p.ok());
  auto photometry = std::make_shared<const Photometry>(std::move(*p));
  const cv::Mat plain = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kPlain));
  const cv::Mat seamless = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kSeamless, photometry));
  ASSERT_EQ(plain.size(), seamless.size());
  // The step at x = 48, frame 1's left edge: the mean residual of the grey
  // line that best takes the world to the layer, right of it less left of it.
  auto step = [&](const cv::Mat& m) {
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int y = 0; y < m.rows; ++y)
      for (int x = 0; x < m.cols; ++x) {
        const double a = f.world.at<float>(y, x), b = m.at<uint8_t>(y, x);
        n += 1, sx += a, sy += b, sxx += a * a, sxy += a * b;
      }
    const double slope = (n * sxy - sx * sy) / (n * sxx - sx * sx), icpt = (sy - slope * sx) / n;
    double left = 0, right = 0;
    for (int y = 0; y < m.rows; ++y)
      for (int x = 32; x < 64; ++x) {
        const double e = m.at<uint8_t>(y, x) - (slope * f.world.at<float>(y, x) + icpt);
        (x < 48 ? left : right) += e;
      }
    return std::abs(right - left) / (16.0 * m.rows);
  };
  EXPECT_GT(step(plain), 15);
  EXPECT_LT(step(seamless), 3);
  // Geometry: the seamless layer is a grey-level line of the world texture
  // everywhere (correlation with it), as plain is within each frame.
  cv::Mat world8;
  f.world(cv::Rect(0, 0, seamless.cols, seamless.rows)).convertTo(world8, CV_8U);
  cv::Mat score;
  cv::matchTemplate(seamless(cv::Rect(8, 8, seamless.cols - 16, seamless.rows - 16)), world8, score,
                    cv::TM_CCOEFF_NORMED);
  cv::Point best;
  double best_score;
  cv::minMaxLoc(score, nullptr, &best_score, nullptr, &best);
  EXPECT_EQ(best, cv::Point(8, 8));  // no shift
  EXPECT_GT(best_score, 0.99);
}

TEST(BeeFree, KeepsTheComebackOfCombAndSaysWhereNoViewShowsIt) {
  const auto dir = testing::TempDir("beefree");
  // Five frames at one pose; a dark "bee" disc wanders: it covers each spot
  // in at most two views of five. A sitting bee covers (10, 10) in all of them.
  const std::vector<double> ones(5, 1.0), zeros(5, 0.0);
  auto edit = [](size_t k, cv::Mat* image, cv::Mat* heat) {
    *heat = cv::Mat(kH, kW, CV_8UC1, cv::Scalar(0));
    const cv::Point walker(20 + 14 * int(k), 40);
    cv::circle(*image, walker, 8, cv::Scalar(5), cv::FILLED);
    cv::circle(*heat, walker, 8, cv::Scalar(255), cv::FILLED);
    cv::circle(*image, cv::Point(10, 10), 5, cv::Scalar(250), cv::FILLED);
    cv::circle(*heat, cv::Point(10, 10), 5, cv::Scalar(255), cv::FILLED);
  };
  Frames f = MakeFrames(dir, 5, 1, 0, 0, ones, zeros, 0, edit);
  const cv::Mat plain = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kPlain));
  const cv::Mat beefree = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kBeeFree));
  const cv::Mat views = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kViews));
  const cv::Mat heat = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kBeeFreeHeat));
  const cv::Point last(20 + 14 * 4, 40);
  EXPECT_EQ(plain.at<uint8_t>(last), 5);  // the last view's bee
  const double truth = f.world.at<float>(last.y, last.x);
  EXPECT_NEAR(beefree.at<uint8_t>(last), truth, 3);
  EXPECT_EQ(views.at<uint8_t>(last), 4 * 32);        // four views of five showed comb there
  EXPECT_EQ(views.at<uint8_t>(cv::Point(10, 10)), 0);  // the sitting bee: no view shows comb
  EXPECT_EQ(heat.at<uint8_t>(cv::Point(10, 10)), 255);  // and the layer says it shows a bee
  EXPECT_EQ(heat.at<uint8_t>(last), 0);
  // The views layer from the bee-free pass (WriteMosaic's one pass for both) is the views layer.
  {
    MosaicOptions o;
    o.write_page = false;
    const MosaicLayer layer = LayerOf(f, MosaicBlend::kBeeFree);
    auto canvas = PlanCanvas(f.scan, {layer}, o);
    ASSERT_TRUE(canvas.ok());
    cv::Mat both(canvas->height, canvas->width, CV_8UC1), from_pass(canvas->height, canvas->width, CV_8UC1);
    auto render = RenderLayer(
        f.scan, layer, *canvas, o,
        [&](int y, const cv::Mat& band) -> Status {
          band.copyTo(both(cv::Rect(0, y, band.cols, band.rows)));
          return Status::Ok();
        },
        nullptr,
        [&](int y, const cv::Mat& band) -> Status {
          band.copyTo(from_pass(cv::Rect(0, y, band.cols, band.rows)));
          return Status::Ok();
        });
    ASSERT_TRUE(render.ok());
    EXPECT_EQ(cv::countNonZero(both != beefree), 0);
    EXPECT_EQ(cv::countNonZero(from_pass != views), 0);
  }
  // Nowhere the wandering bee was does the bee-free layer keep it.
  for (int k = 0; k < 5; ++k) {
    const cv::Point c(20 + 14 * k, 40);
    EXPECT_NEAR(beefree.at<uint8_t>(c), f.world.at<float>(c.y, c.x), 3) << k;
  }
  // Without heatmaps the temporal median alone: the walker covers each spot in at most two of five views.
  fs::remove_all(dir / "heatmaps");
  f.scan.has_heatmaps = false;
  const cv::Mat median = RenderFlat(f.scan, LayerOf(f, MosaicBlend::kBeeFree));
  for (int k = 0; k < 5; ++k) {
    const cv::Point c(20 + 14 * k, 40);
    EXPECT_NEAR(median.at<uint8_t>(c), f.world.at<float>(c.y, c.x), 3) << k;
  }
}

TEST(MosaicPng, WritesTheLayerAndWhereItLies) {
  const auto dir = testing::TempDir("mosaic-png");
  const Frames f = MakeFrames(dir, 2, 1, 40, 0, {1, 1}, {0, 0}, 0);
  MosaicOptions o;
  o.write_page = false;
  MosaicLayer layer = LayerOf(f, MosaicBlend::kPlain);
  layer.poses = {Affine2::Translation(-12.0, 7.0), Affine2::Translation(28.0, 7.0)};
  auto flat = WriteMosaicPng(f.scan, layer, o, dir / "out.png");
  ASSERT_TRUE(flat.ok()) << flat.error().message;
  const cv::Mat png = cv::imread((dir / "out.png").string(), cv::IMREAD_UNCHANGED);
  ASSERT_EQ(png.type(), CV_8UC1);
  EXPECT_EQ(png.cols, 40 + kW);
  EXPECT_EQ(png.rows, kH);
  std::ifstream in(dir / "out.png.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["format"], "combwatch-mosaic-png/1");
  EXPECT_EQ(j["blend"], "plain");
  EXPECT_DOUBLE_EQ(j["origin"][0].get<double>(), -12.0);
  EXPECT_DOUBLE_EQ(j["origin"][1].get<double>(), 7.0);
  EXPECT_DOUBLE_EQ(j["pixel_size"][0].get<double>(), 1.0);
  // Pixel (5, 3) is world (-7, 10): frame 0's pixel (5, 3).
  const cv::Mat frame0 = cv::imread((dir / "frames/frame_0.png").string(), cv::IMREAD_UNCHANGED);
  EXPECT_EQ(png.at<uint8_t>(3, 5), frame0.at<uint8_t>(3, 5));
}

// The hive layout's row: 1920 px frames every 48 px. About every fifth frame
// is drawn (8 views a point), the row's last frame always, and the frames
// kept still cover everything the row covers; a sparse scan keeps all.
TEST(ThinPoses, KeepsAboutViewsFramesAPointAndTheRowsEnds) {
  std::vector<std::optional<Affine2>> row;
  for (int k = 0; k < 41; ++k) row.push_back(Affine2::Translation(48.0 * k, 0));
  for (int k = 40; k >= 0; --k) row.push_back(Affine2::Translation(48.0 * k, 864));  // the next row, back
  const auto kept = ThinPoses(row, 1920, 1080, 8);
  ASSERT_EQ(kept.size(), row.size());
  int n = 0;
  double max_gap = 0, last_x = 0;
  for (size_t k = 0; k < 41; ++k) {
    if (!kept[k]) continue;
    ++n;
    if (k > 0) max_gap = std::max(max_gap, kept[k]->tx - last_x);
    last_x = kept[k]->tx;
  }
  EXPECT_GE(n, 8);
  EXPECT_LE(n, 10);
  EXPECT_TRUE(kept[0] && kept[40] && kept[41] && kept[81]);  // both ends of both rows
  EXPECT_LE(max_gap, 240 + 1e-9);  // 1920 / 8: every point of the row keeps 8 views
  // Sparse: the small preset's 160 px step on 640 px frames keeps every frame.
  std::vector<std::optional<Affine2>> sparse;
  for (int k = 0; k < 8; ++k) sparse.push_back(Affine2::Translation(160.0 * k, 0));
  const auto all = ThinPoses(sparse, 640, 360, 8);
  for (const auto& p : all) EXPECT_TRUE(p);
  EXPECT_EQ(ThinPoses(row, 1920, 1080, 0).size(), row.size());
}

TEST(MosaicBlends, ParseAndName) {
  auto b = ParseMosaicBlends("plain,beefree,plain,views");
  ASSERT_TRUE(b.ok());
  EXPECT_EQ(*b, (std::vector<MosaicBlend>{MosaicBlend::kPlain, MosaicBlend::kBeeFree, MosaicBlend::kViews}));
  EXPECT_FALSE(ParseMosaicBlends("plain,fancy").ok());
  auto empty = ParseMosaicBlends("plain,");
  ASSERT_FALSE(empty.ok());
  EXPECT_NE(empty.error().message.find("empty layer name"), std::string::npos) << empty.error().message;
  EXPECT_STREQ(NameOf(MosaicBlend::kBeeFreeHeat), "beefree-heat");
}

// A misspelt layer is refused before any registration: no solved map is lost to it.
TEST(MapMosaicLayers, ABadLayerIsRefusedBeforeTheWork) {
  const auto dir = testing::TempDir("map-layers");
  ASSERT_EQ(testing::RunCombwatch("sim --preset small -q --rows 1 --cols 3 --out " + (dir / "s").string()), 0);
  EXPECT_EQ(testing::RunCombwatch("map -q " + (dir / "s").string() + " --out " + (dir / "m").string() +
                                  " --mosaic-layers plain,fancy"),
            1);
  EXPECT_FALSE(fs::exists(dir / "m/poses.csv"));
}

// `combwatch fuse` on three sim scans of one comb: other bees, other
// odometry errors, the comb 1-2 mm elsewhere against the gantry's zero. With
// the truth poses as the maps, to_first must be the comb's offset exactly
// (-offset * 25 px per mm at 40 um); a scan of another comb must not fuse.
TEST(Fuse, RegistersScansOfOneCombAndRefusesAnother) {
  const auto dir = testing::TempDir("fuse");
  const std::vector<std::array<double, 2>> offsets = {{0, 0}, {1.5, -0.8}, {-2.0, 1.0}};
  std::string maps;
  for (size_t m = 0; m < offsets.size(); ++m) {
    const fs::path scan = dir / ("s" + std::to_string(m)), map = dir / ("m" + std::to_string(m));
    ASSERT_EQ(testing::RunCombwatch("sim --preset small -q --comb-seed 11 --seed " + std::to_string(m + 1) +
                           " --comb-offset-mm " + std::to_string(offsets[m][0]) + " " +
                           std::to_string(offsets[m][1]) + " --out " + scan.string()),
              0);
    fs::create_directories(map);
    fs::copy_file(scan / "truth.csv", map / "poses.csv");
    std::ofstream(map / "report.json") << nlohmann::json{{"scan_dir", scan.string()}}.dump();
    maps += " " + map.string();
  }
  ASSERT_EQ(testing::RunCombwatch("fuse -q" + maps + " --out " + (dir / "fused").string()), 0);
  std::ifstream in(dir / "fused/fuse.json");
  const auto j = nlohmann::json::parse(in);
  ASSERT_EQ(j["maps"].size(), 3u);
  for (size_t m = 1; m < 3; ++m) {
    const auto& f = j["maps"][m];
    EXPECT_TRUE(f["registered"].get<bool>()) << f.dump();
    EXPECT_NEAR(f["offset_px"][0].get<double>(), -25 * offsets[m][0], 0.5) << f.dump();
    EXPECT_NEAR(f["offset_px"][1].get<double>(), -25 * offsets[m][1], 0.5) << f.dump();
    EXPECT_LT(f["predicted_error_px"].get<double>(), 1.0);
  }
  EXPECT_TRUE(fs::exists(dir / "fused/fused.dzi"));
  EXPECT_TRUE(fs::exists(dir / "fused/fused-views.dzi"));
  EXPECT_TRUE(fs::exists(dir / "fused/fused_poses.csv"));
  // The fused flat layer shows fewer bees than the first scan's bee-free layer (heat of the chosen views).
  ASSERT_EQ(testing::RunCombwatch("fuse -q" + maps + " --png " + (dir / "fh.png").string() + " --layer fused-heat"), 0);
  {
    std::ifstream fj(dir / "fh.png.fuse.json");
    const auto flat_report = nlohmann::json::parse(fj);
    EXPECT_EQ(flat_report["maps"].size(), 3u);  // the registration is kept beside the picture
  }
  ASSERT_EQ(testing::RunCombwatch("mosaic -q " + (dir / "s0").string() + " --poses " + (dir / "m0/poses.csv").string() +
                         " --layer beefree-heat --png " + (dir / "bh.png").string()),
            0);
  auto bee_share = [](const fs::path& png) {
    const cv::Mat m = cv::imread(png.string(), cv::IMREAD_UNCHANGED);
    return double(cv::countNonZero(m > 51)) / double(m.total());
  };
  EXPECT_LT(bee_share(dir / "fh.png"), 0.5 * bee_share(dir / "bh.png"));

  // Another comb: not registered, said why, exit 3; the rest still fused.
  const fs::path other = dir / "other", other_map = dir / "mo";
  ASSERT_EQ(testing::RunCombwatch("sim --preset small -q --comb-seed 99 --seed 4 --out " + other.string()), 0);
  fs::create_directories(other_map);
  fs::copy_file(other / "truth.csv", other_map / "poses.csv");
  ASSERT_EQ(testing::RunCombwatch("fuse -q " + (dir / "m0").string() + " " + other_map.string() + " --scan " +
                         (dir / "s0").string() + " --scan " + other.string() + " --out " + (dir / "f2").string()),
            3);
  std::ifstream in2(dir / "f2/fuse.json");
  const auto j2 = nlohmann::json::parse(in2);
  EXPECT_FALSE(j2["maps"][1]["registered"].get<bool>());
  EXPECT_FALSE(j2["maps"][1]["failure"].get<std::string>().empty());
}

}  // namespace
}  // namespace combwatch
