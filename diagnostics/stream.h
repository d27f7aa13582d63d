// Streaming per-scan diagnosis: the pairs, KLT, triangle check and summary of
// diagnose.h, fed one frame at a time while a scan is being recorded. This is
// the one implementation: DiagnoseScan feeds a recorded scan through it, the
// daemon feeds live frames, so the two cannot disagree.
//
// Contract:
// - AddFrame is called from one thread, in capture order, with the frame's
//   gantry position as the recorded scan will give it (interpolated from the
//   reports that bracket the frame; nullopt = not registered).
// - Rows are tracked as frames arrive (the causal rule of AssignRows). Frame k
//   is paired with the previous `neighbours` frames of its row as soon as both
//   are prepared; decoding, heatmaps, preparation and registration run on the
//   stream's own worker pool. A prepared frame is released once it has left
//   the row window and its pairs are done, so memory holds a few frames.
// - Back-pressure: at most `max_tasks` decode/prepare/pair tasks are queued.
//   With block_when_full (DiagnoseScan) AddFrame waits; without it (the
//   daemon, whose recording must never wait) the frame is not diagnosed and
//   every pair it would have formed is counted in skipped_pairs().
// - Finish(scan) waits for the queued work, then applies the triangle check
//   and computes the summary over the scan as it was recorded (LoadScan of
//   the finished directory), exactly as DiagnoseScan does.
#pragma once

#include <array>
#include <cstddef>
#include <functional>
#include <memory>
#include <optional>
#include <string>

#include <opencv2/core.hpp>

#include "core/result.h"
#include "core/scan/rows.h"
#include "core/scan/scan.h"
#include "diagnostics/diagnose.h"

namespace combwatch {

struct StreamOptions {
  size_t max_tasks = 0;         // queued tasks; 0 = 4 * threads + 2 * neighbours + 4
  bool block_when_full = true;  // false: skip (and count) instead of waiting
  std::string heatmap_source = "none";  // reported in Diagnosis::heatmap_source
  // Called from a worker thread after each pair is measured (metrics).
  std::function<void(const PairDiagnosis&)> on_pair;
};

// One frame for the stream. `image` runs on a worker: decode there (or return
// an image already in memory). `heatmap` (optional) runs after it, given the
// decoded image; an error becomes an issue and the frame goes unweighted.
struct StreamFrame {
  FrameEntry entry;
  std::optional<std::array<double, 2>> position_mm;
  std::function<Result<cv::Mat>()> image;
  std::function<Result<cv::Mat>(const cv::Mat& image)> heatmap;
};

class DiagnosisStream {
 public:
  // Fails on invalid options. `meta` gives mm_to_px and the image size.
  static Result<std::unique_ptr<DiagnosisStream>> Create(const ScanMeta& meta, const DiagnoseOptions& options,
                                                         StreamOptions stream = {});
  ~DiagnosisStream();  // waits for running tasks
  DiagnosisStream(const DiagnosisStream&) = delete;
  DiagnosisStream& operator=(const DiagnosisStream&) = delete;

  void AddFrame(StreamFrame frame);

  // Waits for all queued work, then consistency and summary over `scan`.
  // The stream takes no more frames afterwards.
  Result<Diagnosis> Finish(const Scan& scan, const DiagnoseProgress& progress = nullptr);

  size_t frames_added() const;
  size_t pairs_done() const;
  size_t pairs_planned() const;  // pairs formed so far (done, queued or waiting)
  size_t skipped_pairs() const;  // pairs not measured because the queue was full
  size_t queued_tasks() const;

 private:
  struct Impl;
  explicit DiagnosisStream(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

// mm -> world px through meta.mm_to_px (Scan::OdometryPx for a loose position).
std::array<double, 2> OdometryPx(const ScanMeta& meta, const std::array<double, 2>& position_mm);

}  // namespace combwatch
