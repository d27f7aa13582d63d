#include "daemon/lifecycle/scan_session.h"

#include <cmath>
#include <fstream>
#include <utility>

#include "core/io/atomic_file.h"

namespace fs = std::filesystem;

namespace combwatch::daemon {

namespace {

// A directory name that neither a complete nor a partial scan uses yet.
fs::path FreePartialDir(const fs::path& scans_dir, const std::string& scan_id) {
  std::error_code ec;
  for (int n = 0;; ++n) {
    const std::string stem = n == 0 ? scan_id : scan_id + "-" + std::to_string(n);
    const fs::path complete = scans_dir / stem, partial = scans_dir / (stem + ".partial");
    if (!fs::exists(complete, ec) && !fs::exists(partial, ec)) return partial;
  }
}

// The file name part of a scan id: no separators, no dot files.
bool SafeScanId(const std::string& id) {
  if (id.empty() || id.size() > 128 || id[0] == '.') return false;
  for (char c : id) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' ||
                    c == '_' || c == '.';
    if (!ok) return false;
  }
  return true;
}

}  // namespace

Result<std::unique_ptr<ScanSession>> ScanSession::Start(const fs::path& scans_dir, ScanMeta meta,
                                                        const DiagnoseOptions& diagnose, StreamOptions stream,
                                                        HeatmapFn heatmap, ClockStepOptions clock) {
  if (!SafeScanId(meta.scan_id)) {
    return Error{"scan id '" + meta.scan_id + "' must be 1-128 characters of [A-Za-z0-9._-], not starting with '.'"};
  }
  std::error_code ec;
  fs::create_directories(scans_dir, ec);
  if (ec) return Error::At(scans_dir.string(), 0, "cannot create: " + ec.message());
  std::unique_ptr<ScanSession> s(new ScanSession());
  s->partial_dir_ = FreePartialDir(scans_dir, meta.scan_id);
  const std::string stem = s->partial_dir_.filename().string();
  meta.scan_id = stem.substr(0, stem.size() - std::string(".partial").size());
  s->meta_ = meta;
  s->diagnose_ = diagnose;
  s->stream_options_ = std::move(stream);
  s->heatmap_fn_ = std::move(heatmap);
  std::string why;
  if (!clock.IsValid(&why)) return Error{why};
  s->frame_clock_ = s->position_clock_ = s->can_clock_ = ClockStepFilter(clock);
  if (meta.width > 0 && meta.height > 0) {
    if (Status st = s->EnsureWriter(meta.width, meta.height); !st) return st.error();
  }
  return s;
}

ScanSession::~ScanSession() = default;

const fs::path& ScanSession::dir() const { return partial_dir_; }

Status ScanSession::EnsureWriter(int width, int height) {
  if (writer_) return Status::Ok();
  meta_.width = width;
  meta_.height = height;
  auto writer = ScanWriter::Create(partial_dir_, meta_);
  if (!writer.ok()) return writer.error();
  writer_ = std::make_unique<ScanWriter>(std::move(writer).value());
  auto stream = DiagnosisStream::Create(meta_, diagnose_, stream_options_);
  if (!stream.ok()) return stream.error();
  stream_ = std::move(stream).value();
  for (const auto& p : positions_) {
    if (Status st = writer_->AddPosition(p); !st) return st;
  }
  for (const auto& line : early_can_lines_) {
    if (Status st = writer_->AddCanLogLine(line); !st) return st;
  }
  early_can_lines_.clear();
  return Status::Ok();
}

std::vector<SessionClockStep> ScanSession::TakeClockSteps() { return std::exchange(clock_steps_, {}); }

Status ScanSession::AddPosition(const drivers::PositionReport& report, int64_t received_ns) {
  std::optional<ClockStep> step;
  const int64_t t = position_clock_.Map(report.timestamp_ns, received_ns, &step);
  if (step) {
    clock_steps_.push_back({"positions", *step});
    ++counters_.clock_steps;
  }
  if (!std::isfinite(report.x_mm) || !std::isfinite(report.y_mm) ||
      (!positions_.empty() && t <= positions_.back().timestamp_ns)) {
    ++counters_.positions_rejected;
    return Status::Ok();
  }
  const PositionSample p = RoundedAsRecorded({t, report.x_mm, report.y_mm});
  positions_.push_back(p);
  ++counters_.positions_recorded;
  if (writer_) {
    if (Status st = writer_->AddPosition(p); !st) return st;
  }
  ReleaseBracketed();
  return Status::Ok();
}

Status ScanSession::AddCanLine(const std::string& raw_line, int64_t received_ns) {
  ++counters_.can_lines;
  // A line on a stepped clock is written on the scan's timeline; a line
  // without a timestamp is recorded as it came (readers report it).
  std::string line = raw_line;
  if (auto frame = ParseCandumpLine(raw_line); frame.ok()) {
    std::optional<ClockStep> step;
    const int64_t t = can_clock_.Map(frame->timestamp_ns, received_ns, &step);
    if (step) {
      clock_steps_.push_back({"can_log", *step});
      ++counters_.clock_steps;
    }
    if (t != frame->timestamp_ns) {
      if (auto shifted = ShiftCandumpTimestamp(raw_line, t - frame->timestamp_ns)) line = std::move(*shifted);
    }
  }
  if (writer_) return writer_->AddCanLogLine(line);
  // Before the first frame sets the image size the directory does not exist yet.
  constexpr size_t kMaxEarlyLines = 1 << 20;
  if (early_can_lines_.size() < kMaxEarlyLines) early_can_lines_.push_back(std::move(line));
  return Status::Ok();
}

Status ScanSession::AddFrame(const drivers::CameraFrame& frame, int64_t received_ns) {
  const cv::Mat& image = frame.image;
  std::optional<ClockStep> step;
  const int64_t t = frame_clock_.Map(frame.timestamp_ns, received_ns, &step);
  if (step) {
    clock_steps_.push_back({"frames", *step, next_index_});
    ++counters_.clock_steps;
  }
  if (image.empty() || (image.type() != CV_8UC1 && image.type() != CV_16UC1) ||
      (writer_ && (image.cols != meta_.width || image.rows != meta_.height)) ||
      (last_frame_ns_ && t <= *last_frame_ns_)) {
    ++counters_.frames_rejected;
    return Status::Ok();
  }
  if (Status st = EnsureWriter(image.cols, image.rows); !st) return st;
  cv::Mat heatmap = frame.heatmap;
  if (!heatmap.empty() && (heatmap.type() != CV_8UC1 || heatmap.size() != image.size())) heatmap.release();
  if (Status st = writer_->AddFrame(next_index_, t, image, heatmap); !st) return st;
  if (!last_frame_ns_) first_frame_ns_ = t;
  last_frame_ns_ = t;
  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.png", next_index_);
  pending_.push_back({FrameEntry{next_index_, t, name}, image, heatmap});
  ++next_index_;
  ++counters_.frames_recorded;
  ReleaseBracketed();
  return Status::Ok();
}

// Hands every pending frame that a later report now brackets to the stream.
void ScanSession::ReleaseBracketed() {
  if (!stream_) return;
  while (!pending_.empty()) {
    Pending& f = pending_.front();
    if (positions_.empty() || positions_.back().timestamp_ns < f.entry.timestamp_ns) return;
    StreamFrame sf;
    sf.entry = f.entry;
    sf.position_mm = InterpolatePosition(positions_, f.entry.timestamp_ns);
    if (!sf.position_mm) ++counters_.frames_unpositioned;  // before the first report
    cv::Mat image = f.image, heatmap = f.heatmap;
    sf.image = [image]() -> Result<cv::Mat> { return image; };
    if (heatmap_fn_) sf.heatmap = heatmap_fn_;
    else if (!heatmap.empty() && diagnose_.heatmaps != HeatmapSource::kNone)
      sf.heatmap = [heatmap](const cv::Mat&) -> Result<cv::Mat> { return heatmap; };
    stream_->AddFrame(std::move(sf));
    pending_.pop_front();
  }
}

Result<SessionOutcome> ScanSession::Finish() {
  SessionOutcome out;
  out.counters = counters_;
  out.first_frame_ns = first_frame_ns_;
  out.last_frame_ns = last_frame_ns_.value_or(0);
  if (!writer_) {
    // Nothing was recorded: no directory worth keeping.
    std::error_code ec;
    fs::remove_all(partial_dir_, ec);
    out.dir = partial_dir_;
    return out;
  }
  // Frames after the last report have no position: recorded, not registered.
  out.counters.frames_unpositioned += int64_t(pending_.size());
  counters_.frames_unpositioned = out.counters.frames_unpositioned;
  pending_.clear();
  auto final_dir = writer_->Finish();
  if (!final_dir.ok()) return final_dir.error();
  out.dir = *final_dir;
  auto scan = LoadScan(out.dir);
  if (!scan.ok()) return scan.error();
  auto d = stream_->Finish(*scan);
  if (!d.ok()) return d.error();
  out.skipped_pairs = stream_->skipped_pairs();
  out.diagnosis = std::move(d).value();
  writer_.reset();
  return out;
}

Result<SessionOutcome> ScanSession::Interrupt(const std::string& reason) {
  SessionOutcome out;
  out.interrupted = true;
  out.counters = counters_;
  out.dir = partial_dir_;
  out.first_frame_ns = first_frame_ns_;
  out.last_frame_ns = last_frame_ns_.value_or(0);
  stream_.reset();  // abandons queued registrations
  writer_.reset();  // closes the files; the directory stays .partial
  std::error_code ec;
  if (!fs::exists(partial_dir_, ec)) return out;
  // The marker only says why; the `.partial` name alone already keeps the
  // scan from looking complete. A marker the disk refuses (full) is no reason
  // to lose the scan's history row: it is reported, not an error.
  if (Status st = WriteFileAtomically(partial_dir_ / "interrupted", reason + "\n"); !st) {
    out.marker_error = "cannot write the marker: " + st.error().message;
  }
  return out;
}

}  // namespace combwatch::daemon
