// Fuzzes the scan directory readers: LoadScan (scan.json, frames.csv,
// positions.csv, can.log, gantry.dbc, truth.csv) and LoadFrameImage for every
// frame it lists, with small ImageLimits.
//
// Input layout: parts separated by the line "\n--8<--\n", in this order:
//   scan.json, frames.csv, positions.csv, can.log, truth.csv, gantry.dbc,
//   then the files frames/frame_000000.png, frames/frame_000001.png, ...
// An empty part means the file is absent (so positions.csv can be left out
// and can.log decoded instead). The frames/ directory always exists.
//
// Checked invariants: LoadScan's documented contract (frames in strictly
// increasing index and timestamp order, frame_position_mm parallel to frames,
// truth covering every frame), and images exactly of scan.json's size.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>

#include <opencv2/core/utility.hpp>

#include "core/scan/scan.h"
#include "tests/fuzz/harness.h"

namespace {

namespace fs = std::filesystem;

constexpr std::string_view kSeparator = "\n--8<--\n";
constexpr const char* kFiles[] = {"scan.json", "frames.csv", "positions.csv", "can.log", "truth.csv", "gantry.dbc"};
constexpr size_t kMaxFrameFiles = 4;

void Check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz_scan: invariant violated: %s\n", what);
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerInitialize(int*, char***) {
  cv::setNumThreads(0);  // decode on the fuzzing thread only
  return 0;
}

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const fs::path dir = combwatch::fuzz::ScratchDir() / "scan";
  std::error_code ec;
  fs::create_directories(dir / "frames", ec);
  combwatch::fuzz::ClearDirectory(dir);
  fs::create_directories(dir / "frames", ec);

  const auto parts = combwatch::fuzz::Split(std::string_view(reinterpret_cast<const char*>(data), size), kSeparator);
  constexpr size_t kNamed = std::size(kFiles);
  for (size_t i = 0; i < parts.size() && i < kNamed + kMaxFrameFiles; ++i) {
    if (parts[i].empty()) continue;
    char frame_name[32];
    std::snprintf(frame_name, sizeof frame_name, "frame_%06zu.png", i - kNamed);
    const fs::path path = i < kNamed ? dir / kFiles[i] : dir / "frames" / frame_name;
    combwatch::fuzz::WriteFile(path, parts[i]);
  }

  const auto scan = combwatch::LoadScan(dir);
  if (!scan) {
    Check(!scan.error().message.empty(), "an error without a message");
    return 0;
  }
  Check(scan->frame_position_mm.size() == scan->frames.size(), "frame_position_mm parallel to frames");
  for (size_t k = 1; k < scan->frames.size(); ++k) {
    Check(scan->frames[k].index > scan->frames[k - 1].index, "frame indices increasing");
    Check(scan->frames[k].timestamp_ns > scan->frames[k - 1].timestamp_ns, "frame timestamps increasing");
  }
  for (size_t k = 1; k < scan->positions.size(); ++k)
    Check(scan->positions[k].timestamp_ns > scan->positions[k - 1].timestamp_ns, "positions time-ordered");
  if (scan->has_truth && !scan->frames.empty())
    Check(scan->truth.size() > static_cast<size_t>(scan->frames.back().index), "truth covers every frame");
  for (const auto& issue : scan->issues) Check(!issue.message.empty(), "an issue without a message");

  const combwatch::ImageLimits limits{64, 64};
  for (size_t k = 0; k < scan->frames.size(); ++k) {
    const auto image = combwatch::LoadFrameImage(*scan, k, limits);
    if (!image) continue;
    Check(image->cols == scan->meta.width && image->rows == scan->meta.height, "image of scan.json's size");
    Check(image->channels() == 1, "single-channel image");
  }
  return 0;
}
