// mosaic_metrics: the clear-comb figures of one flat mosaic layer
// (`combwatch mosaic --layer L --png FILE`), for docs/mosaic.md and
// bench/clear_comb.sh.
//
//   mosaic_metrics --png FILE [--heat HEAT.png] [--views VIEWS.png] [--reference REF.png]
//                  [--scan SCAN --poses POSES]
//
// --heat: the share of covered pixels whose heat (plain-heat / beefree-heat
//   layer of the same poses) is above 0.2: how much of the picture shows a bee.
// --views: the share of covered pixels that no view showed as comb (a views
//   layer of the same poses at 0): the floor of any composite's bee share.
// --reference: PSNR of FILE against REF (e.g. the seamless layer of the same
//   scan rendered without bees; canvases placed by their sidecars, so a fused
//   layer compares with one scan's reference) over the pixels both
//   cover, after the least-squares grey-level line that takes FILE to REF (the
//   two photometric estimates may differ by a global gain and offset), and
//   differs_share, the share of those pixels more than 30 grey levels off
//   (what the reference does not show: bees, ghosts; no heatmap needed).
// --scan/--poses: seam visibility. The seams are where the plain layer's last
//   frame changes (frames drawn in capture order under POSES on FILE's canvas,
//   from FILE.json); the figure is the mean squared gradient (central
//   differences) on seam pixels over that on pixels at least 8 px from any
//   seam. 1 means a seam is as busy as the comb around it.
// Prints one line of key=value pairs.
#include <cmath>
#include <cstdio>
#include <fstream>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/scan/scan.h"

using namespace combwatch;

namespace {

// A pixel this far (grey levels) from the reference shows something else: a bee, a ghost.
constexpr double kDifferentLevels = 30;

int Usage() {
  std::fprintf(stderr,
               "usage: mosaic_metrics --png FILE [--heat HEAT.png] [--views VIEWS.png] [--reference REF.png] [--scan SCAN --poses POSES]\n");
  return 2;
}

cv::Mat Read(const std::string& path) {
  cv::Mat m = cv::imread(path, cv::IMREAD_UNCHANGED);
  if (m.empty() || m.type() != CV_8UC1) {
    std::fprintf(stderr, "mosaic_metrics: %s: not an 8-bit grey PNG\n", path.c_str());
    std::exit(1);
  }
  return m;
}

// Owner (frame number + 1, 0 = none) of every canvas pixel under later-on-top.
cv::Mat Owners(const Scan& scan, const PoseTable& poses, const nlohmann::json& sidecar, cv::Size size) {
  const double ox = sidecar["origin"][0], oy = sidecar["origin"][1], px = sidecar["pixel_size"][0];
  cv::Mat owner(size, CV_32SC1, cv::Scalar(0));
  const double w = scan.meta.width, h = scan.meta.height;
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    const size_t i = size_t(scan.frames[k].index);
    if (i >= poses.poses.size() || !poses.poses[i]) continue;
    std::vector<cv::Point> corners;
    for (const auto& [u, v] : {std::pair{-0.5, -0.5}, {w - 0.5, -0.5}, {w - 0.5, h - 0.5}, {-0.5, h - 0.5}}) {
      double x, y;
      poses.poses[i]->Apply(u, v, &x, &y);
      corners.emplace_back(int(std::lround((x - ox) / px)), int(std::lround((y - oy) / px)));
    }
    cv::fillConvexPoly(owner, corners, cv::Scalar(int(k) + 1));
  }
  return owner;
}

}  // namespace

int main(int argc, char** argv) {
  std::string png, heat, views, reference, scan_dir, poses_path;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) std::exit(Usage());
      return argv[++i];
    };
    if (a == "--png") png = next();
    else if (a == "--heat") heat = next();
    else if (a == "--reference") reference = next();
    else if (a == "--views") views = next();
    else if (a == "--scan") scan_dir = next();
    else if (a == "--poses") poses_path = next();
    else return Usage();
  }
  if (png.empty() || scan_dir.empty() != poses_path.empty()) return Usage();
  const cv::Mat image = Read(png);
  std::printf("png=%s", png.c_str());
  if (!heat.empty()) {
    const cv::Mat h = Read(heat);
    // Covered: the heat layers draw 0 where no frame is, as where no bee is;
    // the image's own non-background pixels say what is covered.
    size_t covered = 0, bee = 0;
    for (int y = 0; y < h.rows; ++y)
      for (int x = 0; x < h.cols; ++x) {
        if (image.at<uint8_t>(y, x) == 0) continue;
        ++covered;
        if (h.at<uint8_t>(y, x) > 51) ++bee;
      }
    std::printf(" bee_share=%.5f", covered ? double(bee) / covered : 0.0);
  }
  if (!views.empty()) {
    const cv::Mat v = Read(views);
    size_t covered = 0, none = 0;
    for (int y = 0; y < v.rows && y < image.rows; ++y)
      for (int x = 0; x < v.cols && x < image.cols; ++x) {
        if (image.at<uint8_t>(y, x) == 0) continue;
        ++covered;
        if (v.at<uint8_t>(y, x) == 0) ++none;
      }
    std::printf(" no_clear_view_share=%.5f", covered ? double(none) / covered : 0.0);
  }
  if (!reference.empty()) {
    const cv::Mat r = Read(reference);
    // Two canvases of one world (a fused layer is larger than one scan's):
    // reference pixel (x, y) is image pixel (x + dx, y + dy) by the sidecars.
    int dx = 0, dy = 0;
    {
      std::ifstream a(png + ".json"), b(reference + ".json");
      if (a && b) {
        const auto ja = nlohmann::json::parse(a), jb = nlohmann::json::parse(b);
        dx = int(std::lround(jb["origin"][0].get<double>() - ja["origin"][0].get<double>()));
        dy = int(std::lround(jb["origin"][1].get<double>() - ja["origin"][1].get<double>()));
      }
    }
    auto at = [&](int y, int x) -> double {
      const int yy = y + dy, xx = x + dx;
      return yy < 0 || xx < 0 || yy >= image.rows || xx >= image.cols ? 0.0 : image.at<uint8_t>(yy, xx);
    };
    double n = 0, sx = 0, sy = 0, sxx = 0, sxy = 0;
    for (int y = 0; y < r.rows; ++y)
      for (int x = 0; x < r.cols; ++x) {
        const double a = at(y, x), b = r.at<uint8_t>(y, x);
        if (a == 0 || b == 0) continue;
        n += 1, sx += a, sy += b, sxx += a * a, sxy += a * b;
      }
    const double slope = (n * sxy - sx * sy) / std::max(1e-9, n * sxx - sx * sx);
    const double icpt = (sy - slope * sx) / std::max(1.0, n);
    double se = 0, off = 0;
    for (int y = 0; y < r.rows; ++y)
      for (int x = 0; x < r.cols; ++x) {
        const double a = at(y, x), b = r.at<uint8_t>(y, x);
        if (a == 0 || b == 0) continue;
        const double e = slope * a + icpt - b;
        se += e * e;
        if (std::abs(e) > kDifferentLevels) off += 1;
      }
    std::printf(" psnr_db=%.2f differs_share=%.5f", 10 * std::log10(255.0 * 255.0 / std::max(1e-12, se / std::max(1.0, n))),
                off / std::max(1.0, n));
  }
  if (!scan_dir.empty()) {
    auto scan = LoadScan(scan_dir);
    auto poses = ReadPoseCsv(poses_path);
    if (!scan.ok() || !poses.ok()) {
      std::fprintf(stderr, "mosaic_metrics: %s\n", (!scan.ok() ? scan.error() : poses.error()).message.c_str());
      return 1;
    }
    std::ifstream in(png + ".json");
    const nlohmann::json sidecar = nlohmann::json::parse(in);
    const cv::Mat owner = Owners(*scan, *poses, sidecar, image.size());
    cv::Mat seam(image.size(), CV_8UC1, cv::Scalar(255));  // 0 on seams, for the distance transform
    for (int y = 1; y < owner.rows - 1; ++y)
      for (int x = 1; x < owner.cols - 1; ++x) {
        const int o = owner.at<int>(y, x);
        if (o == 0) continue;
        const int right = owner.at<int>(y, x + 1), down = owner.at<int>(y + 1, x);
        if ((right != 0 && right != o) || (down != 0 && down != o)) seam.at<uint8_t>(y, x) = 0;
      }
    cv::Mat distance;
    cv::distanceTransform(seam, distance, cv::DIST_L2, 3);
    double seam_energy = 0, seam_n = 0, inner_energy = 0, inner_n = 0;
    for (int y = 1; y < image.rows - 1; ++y)
      for (int x = 1; x < image.cols - 1; ++x) {
        if (owner.at<int>(y, x) == 0) continue;
        const uint8_t* r = image.ptr<uint8_t>(y);
        if (r[x - 1] == 0 || r[x + 1] == 0 || image.at<uint8_t>(y - 1, x) == 0 || image.at<uint8_t>(y + 1, x) == 0)
          continue;
        const double gx = 0.5 * (r[x + 1] - r[x - 1]);
        const double gy = 0.5 * (image.at<uint8_t>(y + 1, x) - image.at<uint8_t>(y - 1, x));
        const double e = gx * gx + gy * gy;
        const float d = distance.at<float>(y, x);
        if (d < 1.5) seam_energy += e, seam_n += 1;
        else if (d >= 8) inner_energy += e, inner_n += 1;
      }
    std::printf(" seam_pixels=%.0f seam_visibility=%.3f", seam_n,
                seam_n > 0 && inner_energy > 0 ? (seam_energy / seam_n) / (inner_energy / inner_n) : 0.0);
  }
  std::printf("\n");
  return 0;
}
