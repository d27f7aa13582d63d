// The recorded scan format `combwatch-scan/1` (../shared/SCAN_FORMAT.md, docs/scan-format.md).
//
// LoadScan reads a scan directory. It stops only when scan.json is unreadable
// or invalid or frames.csv is missing; every other defect (a bad row, a bad
// can.log line, a frame file that is missing or leaves the scan directory, a
// non-monotonic timestamp, a frame outside the position time span) becomes a
// ScanIssue naming file and line, the offending item is left out, and the rest
// of the scan is loaded. Callers report issues once and set a non-zero exit
// status when `issues` is not empty.
//
// Frame positions are the linear interpolation of the position samples at the
// frame's timestamp; a frame outside the covered span has no position.
#pragma once

#include <array>
#include <cstdint>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/result.h"

namespace combwatch {

inline constexpr const char* kScanFormat = "combwatch-scan/1";

struct ScanMeta {
  std::string scan_id;
  std::string robot;
  std::string side;
  double pixel_size_um = 40.0;
  int width = 0;   // image_size[0]
  int height = 0;  // image_size[1]
  // odometry.mm_to_px, row-major 2x2; default diag(1000 / pixel_size_um).
  std::array<double, 4> mm_to_px = {25.0, 0.0, 0.0, 25.0};
};

struct FrameEntry {
  int index = 0;             // capture order, from 0
  int64_t timestamp_ns = 0;  // same clock as positions
  std::string file;          // relative to frames/, validated not to leave it
};

struct PositionSample {
  int64_t timestamp_ns = 0;
  double x_mm = 0;
  double y_mm = 0;
};

struct ScanIssue {
  std::string file;  // path relative to the scan directory, e.g. "frames.csv"
  int line = 0;      // 1-based; 0 when not about a line
  std::string message;
  std::string ToString() const;  // "frames.csv:12: timestamp not increasing"
};

struct CanLogStats {
  int64_t frames = 0;            // CAN frames read
  int64_t position_reports = 0;  // frames decoded as positions
  int64_t error_frames = 0;      // CAN error frames (CAN_ERR_FLAG)
  int64_t bad_lines = 0;         // lines that could not be parsed
};

struct Scan {
  std::filesystem::path dir;
  ScanMeta meta;
  std::vector<FrameEntry> frames;          // valid rows, in index order
  std::vector<PositionSample> positions;   // time-ordered
  // Parallel to `frames`: interpolated gantry position in mm, if covered.
  std::vector<std::optional<std::array<double, 2>>> frame_position_mm;
  bool has_heatmaps = false;  // heatmaps/ directory exists
  bool has_truth = false;
  std::vector<Affine2> truth;  // indexed by frame index when has_truth (missing rows are identity and reported)
  CanLogStats can;             // when positions came from can.log
  std::vector<ScanIssue> issues;

  // Odometry pose translation of frames[k] in world pixels (mm_to_px * p), if positioned.
  std::optional<std::array<double, 2>> OdometryPx(size_t k) const;
};

// The position at t_ns, linearly interpolated between the samples that
// bracket it (time-ordered samples); nullopt outside their span. LoadScan
// positions frames with it.
std::optional<std::array<double, 2>> InterpolatePosition(const std::vector<PositionSample>& samples, int64_t t_ns);

// The sample as positions.csv stores it (1e-6 mm), so that a recorder can use
// exactly the values a reader of the scan will see.
PositionSample RoundedAsRecorded(const PositionSample& p);

// Reads and validates a scan directory (see file comment).
Result<Scan> LoadScan(const std::filesystem::path& dir);

// Limits applied before any allocation when decoding images.
struct ImageLimits {
  int max_width = 16384;
  int max_height = 16384;
};

// Decodes frames[k] (8- or 16-bit single-channel PNG or TIFF). Checks the file
// stays inside frames/, reads the header first and rejects a size other than
// meta.width x meta.height or above `limits` before decoding. Returns CV_8UC1
// or CV_16UC1.
Result<cv::Mat> LoadFrameImage(const Scan& scan, size_t k, const ImageLimits& limits = {});

// Reads heatmaps/<file of frames[k]> as CV_8UC1 of the frame's size; an error
// if absent or malformed.
Result<cv::Mat> LoadHeatmap(const Scan& scan, size_t k, const ImageLimits& limits = {});

// A pose file in the columns of truth.csv (`index,a,b,tx,c,d,ty`, indices
// increasing): poses.csv of a map, or truth.csv itself.
struct PoseTable {
  std::vector<std::optional<Affine2>> poses;  // by frame index; nullopt where the file has no valid row
  std::vector<ScanIssue> issues;              // bad rows ("<path>:<line>: ..."), left out
};

// Reads a pose file: the one reader of truth.csv and poses.csv (the mosaic,
// `combwatch evaluate`, the scan loader). An error when it cannot be opened or
// its header is not the one above; every bad row (not 7 columns, a bad index,
// a value that is not finite, an index not above the previous one, a singular
// pose) becomes an issue naming file and line, and the rest is read.
Result<PoseTable> ReadPoseCsv(const std::filesystem::path& path);

// Writes a scan directory. Used by the simulator and the daemon's recorder.
// Images are written to a temporary name and renamed, and each frames.csv row
// is appended and flushed only after its image is in place, so a crash leaves
// a readable prefix of the scan. If `dir` ends in ".partial", Finish() renames
// it to the name without the suffix: a scan without the suffix is complete.
// When CAN lines were written but no position, Finish() removes the
// header-only positions.csv so that readers decode can.log instead.
// Not thread-safe: one writer thread per scan.
class ScanWriter {
 public:
  static Result<ScanWriter> Create(const std::filesystem::path& dir, const ScanMeta& meta);
  ScanWriter(ScanWriter&&) noexcept;
  ScanWriter& operator=(ScanWriter&&) noexcept;
  ScanWriter(const ScanWriter&) = delete;
  ScanWriter& operator=(const ScanWriter&) = delete;
  ~ScanWriter();

  // image: CV_8UC1 or CV_16UC1 of meta size; heatmap: empty or CV_8UC1.
  // File name is frame_%06d.png.
  Status AddFrame(int index, int64_t timestamp_ns, const cv::Mat& image, const cv::Mat& heatmap = cv::Mat());
  Status AddPosition(const PositionSample& p);
  // Raw candump -l lines for can.log (without newline).
  Status AddCanLogLine(const std::string& line);
  Status WriteTruth(const std::vector<Affine2>& truth);
  // Flushes, closes and (for ".partial") renames. Returns the final directory.
  Result<std::filesystem::path> Finish();

  const std::filesystem::path& dir() const;

 private:
  struct Impl;
  explicit ScanWriter(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace combwatch
