// Frame decode and preparation, one thread (issue 19, docs/mapping.md):
//
//   prepare_bench SCAN [--frames N]
//
// For the first N frames of a recorded scan (their PNG bytes read into memory
// first, so the disk is not timed):
//   - decode: OpenCV's imdecode (libpng) and, when built with it, libspng;
//   - the recorder's PNG compression level: encode time, size and decode time
//     per level (OpenCV's encoder, the one the recorder uses);
//   - PrepareFrame with the mapping job's options (3 levels) and with the
//     diagnostics' (1 level), and its bytes per frame, against the same
//     definitions as whole-image OpenCV calls (the implementation before);
//   - the machine's streaming bandwidth (a large copy), the floor a pass over
//     a 1920x1080 float image cannot beat.
// Median over the frames, milliseconds.
#include <algorithm>
#include <chrono>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <iterator>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "core/image/preprocess.h"
#include "core/scan/png_decode.h"
#include "core/scan/scan.h"
#include "daemon/process/memory.h"

#ifdef COMBWATCH_HAVE_SPNG
#include <spng.h>
#endif

namespace {

using Clock = std::chrono::steady_clock;

double Ms(Clock::time_point a, Clock::time_point b) { return std::chrono::duration<double, std::milli>(b - a).count(); }

double Median(std::vector<double> v) {
  if (v.empty()) return 0;
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

template <typename F>
double TimeMedian(size_t n, F f) {
  std::vector<double> t;
  for (size_t k = 0; k < n; ++k) {
    const auto a = Clock::now();
    f(k);
    t.push_back(Ms(a, Clock::now()));
  }
  return Median(t);
}

#ifdef COMBWATCH_HAVE_SPNG
cv::Mat SpngDecode(const std::vector<uchar>& bytes) {
  spng_ctx* ctx = spng_ctx_new(0);
  spng_set_png_buffer(ctx, bytes.data(), bytes.size());
  spng_ihdr ihdr;
  cv::Mat out;
  if (spng_get_ihdr(ctx, &ihdr) == 0) {
    const bool sixteen = ihdr.bit_depth == 16;
    out.create(int(ihdr.height), int(ihdr.width), sixteen ? CV_16UC1 : CV_8UC1);
    const int fmt = sixteen ? SPNG_FMT_RAW : SPNG_FMT_G8;
    if (spng_decode_image(ctx, out.data, out.total() * out.elemSize(), fmt, 0) != 0) out.release();
    // PNG is big-endian; the raw 16-bit format keeps the file's byte order.
    if (sixteen && !out.empty())
      for (size_t k = 0; k < out.total(); ++k) {
        uint16_t& p = out.ptr<uint16_t>()[k];
        p = uint16_t((p >> 8) | (p << 8));
      }
  }
  spng_ctx_free(ctx);
  return out;
}
#endif

// The preparation as it was before it was fused (issue 19): the same
// definitions as whole-image OpenCV calls, each allocating its plane. The
// before of the before/after, in the same binary.
size_t ReferencePrepare(const cv::Mat& image, int levels) {
  const double sigma = combwatch::PreprocessOptions{}.local_sigma_px;
  auto local_mean = [&](const cv::Mat& in) {
    cv::Mat small, blurred, out;
    cv::resize(in, small, cv::Size((in.cols + 3) / 4, (in.rows + 3) / 4), 0, 0, cv::INTER_AREA);
    cv::GaussianBlur(small, blurred, cv::Size(0, 0), sigma / 4, sigma / 4, cv::BORDER_REFLECT);
    cv::resize(blurred, out, in.size(), 0, 0, cv::INTER_LINEAR);
    return out;
  };
  cv::Mat f;
  image.convertTo(f, CV_32F, image.depth() == CV_8U ? 1.0 / 255 : 1.0 / 65535);
  const cv::Mat c = f - local_mean(f);
  cv::Mat var = local_mean(c.mul(c)), denominator;
  cv::sqrt(var + 1e-4, denominator);
  cv::Mat raw = c / (6.0 * denominator) + 0.5;
  size_t bytes = 0;
  for (int l = 0; l < levels; ++l) {
    if (l > 0) {
      cv::Mat down;
      cv::pyrDown(raw, down);
      raw = down;
    }
    cv::Mat smooth, gx, gy, mag;
    cv::GaussianBlur(raw, smooth, cv::Size(0, 0), 1.0, 1.0, cv::BORDER_REPLICATE);
    cv::Sobel(smooth, gx, CV_32F, 1, 0, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
    cv::Sobel(smooth, gy, CV_32F, 0, 1, 3, 1.0 / 8, 0, cv::BORDER_REPLICATE);
    bytes += 3 * smooth.total() * 4;
    if (l == 0) {
      cv::magnitude(gx, gy, mag);
      bytes += mag.total() * 4;
    }
  }
  return bytes;
}

}  // namespace

int main(int argc, char** argv) {
  if (argc < 2) {
    std::fprintf(stderr, "usage: prepare_bench SCAN [--frames N]\n");
    return 2;
  }
  size_t n = 20;
  for (int a = 2; a + 1 < argc; a += 2)
    if (std::strcmp(argv[a], "--frames") == 0) n = size_t(std::max(1, std::atoi(argv[a + 1])));
  cv::setNumThreads(1);
  combwatch::KeepLargeAllocations();  // as the combwatch binary does
  auto scan = combwatch::LoadScan(argv[1]);
  if (!scan.ok()) {
    std::fprintf(stderr, "%s\n", scan.error().message.c_str());
    return 1;
  }
  n = std::min(n, scan->frames.size());
  std::vector<std::vector<uchar>> files(n);
  std::vector<cv::Mat> images(n);
  for (size_t k = 0; k < n; ++k) {
    std::ifstream in(scan->dir / "frames" / scan->frames[k].file, std::ios::binary);
    files[k].assign(std::istreambuf_iterator<char>(in), {});
    images[k] = cv::imdecode(files[k], cv::IMREAD_UNCHANGED);
    if (images[k].empty()) {
      std::fprintf(stderr, "frame %zu does not decode\n", k);
      return 1;
    }
  }
  const cv::Mat& first = images[0];
  std::printf("scan %s: %zu frames of %dx%d, %d-bit, %.0f KB per file\n", argv[1], n, first.cols, first.rows,
              first.depth() == CV_16U ? 16 : 8, double(files[0].size()) / 1024);

  std::printf("\n| stage | ms per frame (median) |\n| --- | --- |\n");
  const double cv_decode = TimeMedian(n, [&](size_t k) { cv::imdecode(files[k], cv::IMREAD_UNCHANGED); });
  std::printf("| decode, OpenCV imdecode (libpng) | %.2f |\n", cv_decode);
  const double own_decode = TimeMedian(n, [&](size_t k) {
    cv::Mat m;
    if (combwatch::DecodeGrayPng(files[k], &m) != combwatch::PngDecode::kDecoded ||
        cv::norm(m, images[k], cv::NORM_INF) != 0)
      std::fprintf(stderr, "DecodeGrayPng differs on %zu\n", k);
  });
  std::printf("| decode, DecodeGrayPng (libdeflate, what LoadFrameImage uses) | %.2f |\n", own_decode);
#ifdef COMBWATCH_HAVE_SPNG
  const double spng_decode = TimeMedian(n, [&](size_t k) {
    cv::Mat m = SpngDecode(files[k]);
    if (m.empty() || cv::norm(m, images[k], cv::NORM_INF) != 0) std::fprintf(stderr, "spng differs on %zu\n", k);
  });
  std::printf("| decode, libspng | %.2f |\n", spng_decode);
#endif
  for (int levels : {1, 3}) {
    const double t = TimeMedian(n, [&](size_t k) { ReferencePrepare(images[k], levels); });
    std::printf("| before: whole-image OpenCV calls, %d level%s | %.2f |\n", levels, levels > 1 ? "s" : "", t);
  }
  for (int levels : {1, 3}) {
    combwatch::PreprocessOptions o;
    o.levels = levels;
    size_t bytes = 0;
    const double t = TimeMedian(n, [&](size_t k) {
      auto p = combwatch::PrepareFrame(images[k], cv::Mat(), o);
      bytes = p.ok() ? p->bytes() : 0;
    });
    std::printf("| PrepareFrame, %d level%s (%.1f MB held) | %.2f |\n", levels, levels > 1 ? "s" : "", bytes / 1e6,
                t);
  }

  std::printf("\n| PNG level | encode ms | KB | decode ms, libpng | decode ms, DecodeGrayPng |\n| --- | --- | --- | --- | --- |\n");
  for (int level : {-1, 0, 1, 3, 6, 9}) {
    std::vector<std::vector<uchar>> enc(n);
    // -1: OpenCV's default, which the recorder uses (level 1, the Sub filter, the RLE strategy).
    const std::vector<int> params =
        level < 0 ? std::vector<int>{} : std::vector<int>{cv::IMWRITE_PNG_COMPRESSION, level};
    const double te = TimeMedian(n, [&](size_t k) { cv::imencode(".png", images[k], enc[k], params); });
    double kb = 0;
    for (const auto& e : enc) kb += double(e.size()) / 1024 / double(n);
    const double td = TimeMedian(n, [&](size_t k) { cv::imdecode(enc[k], cv::IMREAD_UNCHANGED); });
    const double tf = TimeMedian(n, [&](size_t k) {
      cv::Mat m;
      combwatch::DecodeGrayPng(enc[k], &m);
    });
    if (level < 0)
      std::printf("| default (the recorder's) | %.2f | %.0f | %.2f | %.2f |\n", te, kb, td, tf);
    else
      std::printf("| %d | %.2f | %.0f | %.2f | %.2f |\n", level, te, kb, td, tf);
  }

  // Streaming bandwidth: copy 256 MB (read + write), best of 5.
  const size_t bytes = size_t(256) << 20;
  std::vector<char> src(bytes, 1), dst(bytes, 0);
  double best = 1e9;
  for (int r = 0; r < 5; ++r) {
    const auto a = Clock::now();
    std::memcpy(dst.data(), src.data(), bytes);
    best = std::min(best, Ms(a, Clock::now()));
  }
  const double gbs = 2.0 * double(bytes) / (best * 1e-3) / 1e9;
  const double frame_pass = 2.0 * 4.0 * first.total() / (gbs * 1e9) * 1e3;
  std::printf("\nstreaming bandwidth (memcpy, read + write): %.1f GB/s; one float pass (read + write) over a "
              "%dx%d frame: %.2f ms\n",
              gbs, first.cols, first.rows, frame_pass);
  return 0;
}
