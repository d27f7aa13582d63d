// One scan being recorded by the daemon: frames and position reports in, a
// combwatch-scan/1 directory and the scan's diagnosis out.
//
// Recording: the scan is written to `<scans_dir>/<scan_id>.partial/` through
// ScanWriter (each frame in place before its frames.csv row) and renamed to
// `<scans_dir>/<scan_id>/` only by Finish(), so a crash never leaves a
// half-written scan that looks complete. Interrupt() keeps the `.partial`
// directory and marks it with an `interrupted` file.
//
// Diagnosis: a frame goes to the DiagnosisStream once position reports
// bracket its timestamp, with the position interpolated from exactly the
// samples written to positions.csv (rounded as the file rounds them), so the
// stream sees what `combwatch diagnose` will read back. Frames never covered
// by reports are recorded but not registered (counted).
//
// Timeline: live frames and reports are stamped on the host's wall clock,
// which can step (NTP, an operator). Each stream (frames, reports, candump
// lines) goes through its own ClockStepFilter, fed with the monotonic time
// the item was received at, so a step is removed before anything is written
// and the scan keeps one timeline (SCAN_FORMAT.md: one clock for frames and
// positions). The steps are counted and handed to the daemon to log.
//
// Not thread-safe: the daemon's recorder thread owns the session.
#pragma once

#include <array>
#include <cstdint>
#include <deque>
#include <functional>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/result.h"
#include "core/scan/clock_steps.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/stream.h"
#include "drivers/sources.h"

namespace combwatch::daemon {

struct SessionCounters {
  int64_t frames_recorded = 0;
  int64_t frames_unpositioned = 0;  // never bracketed by position reports: not registered
  int64_t frames_rejected = 0;      // wrong size/format or timestamp not increasing: not recorded
  int64_t positions_recorded = 0;
  int64_t positions_rejected = 0;   // duplicated, out-of-order or non-finite
  int64_t can_lines = 0;
  int64_t clock_steps = 0;          // steps of an item clock removed from the timeline
};

// A clock step removed from one of the session's streams.
struct SessionClockStep {
  std::string stream;  // "frames", "positions", "can_log"
  ClockStep step;
  int64_t frame_index = -1;  // frames: the first frame on the stepped clock
};

struct SessionOutcome {
  std::filesystem::path dir;  // final directory (or the .partial one when interrupted)
  bool interrupted = false;
  std::optional<Diagnosis> diagnosis;  // absent when interrupted or nothing was recorded
  SessionCounters counters;
  size_t skipped_pairs = 0;
  int64_t first_frame_ns = 0, last_frame_ns = 0;
  std::string marker_error;  // Interrupt: the `interrupted` marker could not be written (disk full)
};

class ScanSession {
 public:
  // Creates `<scans_dir>/<meta.scan_id>.partial/` (a numeric suffix is added
  // when a scan of that id exists already). meta.width/height may be 0: the
  // first frame then sets them.
  // `heatmap` (optional) computes a frame's bee heatmap for the diagnosis
  // (an ONNX detector); without it the recorded heatmap, if the frame came
  // with one, is used, unless diagnose.heatmaps is kNone.
  // `clock`: the step filter of every stream (rate 0: timestamps are kept as given).
  using HeatmapFn = std::function<Result<cv::Mat>(const cv::Mat& image)>;
  static Result<std::unique_ptr<ScanSession>> Start(const std::filesystem::path& scans_dir, ScanMeta meta,
                                                    const DiagnoseOptions& diagnose, StreamOptions stream,
                                                    HeatmapFn heatmap = nullptr, ClockStepOptions clock = {0});
  ~ScanSession();
  ScanSession(const ScanSession&) = delete;
  ScanSession& operator=(const ScanSession&) = delete;

  // Errors only when the disk refused a write (ENOSPC, EIO): recording
  // cannot go on. Bad data is counted and left out, never an error.
  // `received_ns`: the monotonic time the item was received (the clock
  // filters' reference; not read when they are off). Per stream, receipt
  // times must not decrease.
  Status AddPosition(const drivers::PositionReport& report, int64_t received_ns = 0);
  Status AddCanLine(const std::string& candump_line, int64_t received_ns = 0);
  Status AddFrame(const drivers::CameraFrame& frame, int64_t received_ns = 0);

  // The clock steps removed since the last call, oldest first.
  std::vector<SessionClockStep> TakeClockSteps();

  // Closes the scan: renames it complete, loads it back and finishes the diagnosis.
  Result<SessionOutcome> Finish();
  // Keeps the .partial directory, marks it interrupted; no diagnosis.
  Result<SessionOutcome> Interrupt(const std::string& reason);

  const ScanMeta& meta() const { return meta_; }
  const std::filesystem::path& dir() const;
  const SessionCounters& counters() const { return counters_; }

 private:
  ScanSession() = default;
  Status EnsureWriter(int width, int height);
  void ReleaseBracketed();

  std::filesystem::path partial_dir_;
  ScanMeta meta_;
  DiagnoseOptions diagnose_;
  StreamOptions stream_options_;
  HeatmapFn heatmap_fn_;
  std::unique_ptr<ScanWriter> writer_;
  std::unique_ptr<DiagnosisStream> stream_;
  std::vector<PositionSample> positions_;  // as written (rounded like positions.csv)
  std::vector<std::string> early_can_lines_;  // before the first frame creates the directory
  struct Pending {
    FrameEntry entry;
    cv::Mat image, heatmap;
  };
  std::deque<Pending> pending_;  // recorded frames waiting for a report after them
  int next_index_ = 0;
  std::optional<int64_t> last_frame_ns_;
  int64_t first_frame_ns_ = 0;
  SessionCounters counters_;
  ClockStepFilter frame_clock_, position_clock_, can_clock_;
  std::vector<SessionClockStep> clock_steps_;
};

}  // namespace combwatch::daemon
