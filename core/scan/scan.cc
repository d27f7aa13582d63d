#include "core/scan/scan.h"

#include <fcntl.h>
#include <stdio_ext.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <charconv>
#include <climits>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <limits>
#include <string_view>
#include <system_error>
#include <variant>

#include <nlohmann/json.hpp>
#include <opencv2/imgcodecs.hpp>

#include "core/io/atomic_file.h"
#include "core/scan/can.h"
#include "core/scan/image_header.h"
#include "core/scan/png_decode.h"
#include "core/scan/scan_internal.h"

namespace combwatch {
namespace fs = std::filesystem;
using scan_detail::FilePtr;
using scan_detail::Printable;

namespace {

// Bounds applied before anything is allocated for untrusted input.
constexpr size_t kMaxLineChars = 4096;                 // one line of any text file, without "\r\n"
constexpr uint64_t kMaxJsonBytes = 1ULL << 20;         // scan.json
constexpr uint64_t kMaxDbcBytes = 16ULL << 20;         // gantry.dbc
constexpr uint64_t kMaxCsvBytes = 256ULL << 20;        // frames.csv, positions.csv, truth.csv
constexpr uint64_t kMaxCanLogBytes = 4ULL << 30;       // can.log (only position reports are kept)
constexpr uint64_t kMaxImageFileBytes = 1ULL << 30;    // one frame or heatmap file
constexpr int64_t kMaxFrameIndex = 1'000'000;          // truth is a vector indexed by frame index
constexpr int kMaxIssuesPerFile = 200;                 // further issues are counted in one summary issue

constexpr std::string_view kFramesHeader = "index,timestamp_ns,file";
constexpr std::string_view kPositionsHeader = "timestamp_ns,x_mm,y_mm";
constexpr std::string_view kTruthHeader = "index,a,b,tx,c,d,ty";
constexpr std::string_view kPartialSuffix = ".partial";

// ---------------------------------------------------------------------------
// Reading text files

// Collects the issues of one file, at most kMaxIssuesPerFile of them; the
// rest are summarised in one issue when the sink goes out of scope.
class IssueSink {
 public:
  IssueSink(std::vector<ScanIssue>* out, std::string file) : out_(out), file_(std::move(file)) {}
  IssueSink(const IssueSink&) = delete;
  IssueSink& operator=(const IssueSink&) = delete;
  ~IssueSink() {
    if (suppressed_ > 0)
      out_->push_back({file_, 0, std::to_string(suppressed_) + " more issues in this file not listed"});
  }
  void Add(int line, std::string message) {
    if (listed_ < kMaxIssuesPerFile) {
      out_->push_back({file_, line, std::move(message)});
      ++listed_;
    } else {
      ++suppressed_;
    }
  }

 private:
  std::vector<ScanIssue>* out_;
  std::string file_;
  int listed_ = 0;
  int64_t suppressed_ = 0;
};

// Splits a file into lines without ever holding more than kMaxLineChars of one.
class LineReader {
 public:
  struct Line {
    int number = 0;         // 1-based
    std::string_view text;  // without "\n" and a trailing "\r"; valid until the next call
    bool too_long = false;  // text is cut; the line is to be rejected
  };

  explicit LineReader(FilePtr file) : file_(std::move(file)), buffer_(64 * 1024) {}

  // False at the end of the file.
  bool Next(Line* out) {
    line_.clear();
    bool too_long = false;
    bool consumed = false;
    while (true) {
      if (pos_ == filled_) {
        if (eof_) break;
        filled_ = std::fread(buffer_.data(), 1, buffer_.size(), file_.get());
        pos_ = 0;
        if (filled_ == 0) {
          eof_ = true;
          read_error_ = std::ferror(file_.get()) != 0;
          break;
        }
      }
      consumed = true;
      const char* start = buffer_.data() + pos_;
      const char* newline = static_cast<const char*>(std::memchr(start, '\n', filled_ - pos_));
      const size_t take = newline ? static_cast<size_t>(newline - start) : filled_ - pos_;
      // Keep one extra character for a trailing '\r'.
      if (!too_long) {
        if (line_.size() + take > kMaxLineChars + 1) {
          too_long = true;
        } else {
          line_.append(start, take);
        }
      }
      pos_ += take;
      if (newline) {
        ++pos_;
        break;
      }
    }
    if (!consumed) return false;
    if (!line_.empty() && line_.back() == '\r') line_.pop_back();
    if (line_.size() > kMaxLineChars) too_long = true;
    ++line_number_;
    out->number = line_number_ < INT_MAX ? static_cast<int>(line_number_) : INT_MAX;
    out->text = line_;
    out->too_long = too_long;
    return true;
  }

  bool read_error() const { return read_error_; }

 private:
  FilePtr file_;
  std::vector<char> buffer_;
  size_t pos_ = 0, filled_ = 0;
  bool eof_ = false, read_error_ = false;
  int64_t line_number_ = 0;
  std::string line_;
};

// Passes every non-empty line of `reader` to row(number, text). Lines that
// are too long become issues; empty lines are tolerated at the end of the
// file only. Returns the number of rejected lines.
template <typename RowFn>
int64_t ForEachLine(LineReader& reader, IssueSink& issues, RowFn&& row) {
  int64_t rejected = 0;
  int empty_run_start = 0, empty_run_length = 0;
  LineReader::Line line;
  while (reader.Next(&line)) {
    if (line.text.empty() && !line.too_long) {
      if (empty_run_length++ == 0) empty_run_start = line.number;
      continue;
    }
    if (empty_run_length > 0) {
      issues.Add(empty_run_start,
                 empty_run_length == 1 ? "empty line" : std::to_string(empty_run_length) + " empty lines");
      rejected += empty_run_length;
      empty_run_length = 0;
    }
    if (line.too_long) {
      issues.Add(line.number, "line longer than " + std::to_string(kMaxLineChars) + " characters");
      ++rejected;
      continue;
    }
    row(line.number, line.text);
  }
  if (reader.read_error()) issues.Add(0, "read error; the rest of the file is ignored");
  return rejected;
}

// Checks the header line, then passes the data rows on. False (and an issue)
// when the header is not exactly `header`: then no row is used.
template <typename RowFn>
bool ForEachCsvRow(LineReader& reader, std::string_view header, IssueSink& issues, RowFn&& row) {
  LineReader::Line line;
  if (!reader.Next(&line)) {
    issues.Add(1, "empty file; expected the header \"" + std::string(header) + "\"");
    return false;
  }
  if (line.too_long || line.text != header) {
    issues.Add(1, "expected the header \"" + std::string(header) + "\", got " + Printable(line.text) +
                      "; the file is ignored");
    return false;
  }
  ForEachLine(reader, issues, row);
  return true;
}

// Splits on ',' into exactly n fields. Returns the actual field count.
size_t SplitFields(std::string_view line, std::string_view* fields, size_t n) {
  size_t count = 0;
  size_t start = 0;
  while (true) {
    const size_t comma = line.find(',', start);
    const std::string_view field = line.substr(start, comma == std::string_view::npos ? line.npos : comma - start);
    if (count < n) fields[count] = field;
    ++count;
    if (comma == std::string_view::npos) break;
    start = comma + 1;
  }
  return count;
}

bool ParseInt64(std::string_view s, int64_t* out) {
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size();
}

bool ParseFiniteDouble(std::string_view s, double* out) {
  if (s.empty()) return false;
  const auto r = std::from_chars(s.data(), s.data() + s.size(), *out);
  return r.ec == std::errc() && r.ptr == s.data() + s.size() && std::isfinite(*out);
}

bool ParseFrameIndex(std::string_view s, int* out) {
  int64_t v = 0;
  if (!ParseInt64(s, &v) || v < 0 || v > kMaxFrameIndex) return false;
  *out = static_cast<int>(v);
  return true;
}

std::string FrameIndexRule() { return "a non-negative integer up to " + std::to_string(kMaxFrameIndex); }

Result<std::string> ReadSmallFile(const fs::path& path, uint64_t max_bytes) {
  auto opened = scan_detail::OpenRegularFile(path, max_bytes);
  if (!opened) return opened.error();
  std::string text(static_cast<size_t>(opened->size_bytes), '\0');
  const size_t n = std::fread(text.data(), 1, text.size(), opened->file.get());
  if (std::ferror(opened->file.get())) return Error{"read error"};
  text.resize(n);
  return text;
}

// ---------------------------------------------------------------------------
// Paths

// `relative` (a name from frames.csv) resolved under `root`, refusing absolute
// names, ".." components and symlinks that lead out of `root`. Returns the
// resolved path; the error text does not name the file.
Result<fs::path> ResolveInside(const fs::path& root, std::string_view relative) {
  if (relative.empty()) return Error{"empty file name"};
  if (relative.find('\0') != std::string_view::npos) return Error{"file name contains a NUL byte"};
  const fs::path rel(relative);
  if (rel.is_absolute() || rel.has_root_path()) return Error{"absolute file name is not allowed"};
  for (const auto& part : rel)
    if (part == "..") return Error{"file name with \"..\" is not allowed"};
  std::error_code ec;
  const fs::path canonical_root = fs::weakly_canonical(root, ec);
  if (ec) return Error{"cannot resolve " + root.string() + ": " + ec.message()};
  const fs::path resolved = fs::weakly_canonical(root / rel, ec);
  if (ec) return Error{"cannot resolve: " + ec.message()};
  // resolved must be canonical_root plus at least one more component.
  auto r = resolved.begin();
  for (auto c = canonical_root.begin(); c != canonical_root.end(); ++c, ++r) {
    if (c->empty()) continue;  // trailing separator of the root
    if (r == resolved.end() || *r != *c) return Error{"file name resolves outside its directory"};
  }
  while (r != resolved.end() && r->empty()) ++r;
  if (r == resolved.end()) return Error{"file name resolves outside its directory"};
  return resolved;
}

// ---------------------------------------------------------------------------
// scan.json

Result<ScanMeta> ParseMeta(const std::string& text) {
  nlohmann::json j;
  try {
    j = nlohmann::json::parse(text);
  } catch (const nlohmann::json::exception& e) {
    return Error{std::string("invalid JSON: ") + e.what()};
  }
  if (!j.is_object()) return Error{"not a JSON object"};

  const auto format = j.find("format");
  if (format == j.end() || !format->is_string())
    return Error{std::string("missing \"format\" (this reader supports \"") + kScanFormat + "\")"};
  const std::string version = format->get<std::string>();
  if (version != kScanFormat)
    return Error{"unsupported format " + Printable(version) + " (this reader supports \"" + kScanFormat + "\")"};

  ScanMeta meta;
  for (auto [key, field] : {std::pair{"scan_id", &meta.scan_id}, std::pair{"robot", &meta.robot},
                            std::pair{"side", &meta.side}}) {
    const auto it = j.find(key);
    if (it == j.end() || !it->is_string()) return Error{std::string("\"") + key + "\" must be a string"};
    *field = it->get<std::string>();
  }

  const auto pixel = j.find("pixel_size_um");
  if (pixel == j.end() || !pixel->is_number()) return Error{"\"pixel_size_um\" must be a number"};
  meta.pixel_size_um = pixel->get<double>();
  if (!std::isfinite(meta.pixel_size_um) || meta.pixel_size_um <= 0) return Error{"\"pixel_size_um\" must be > 0"};

  const auto size = j.find("image_size");
  if (size == j.end() || !size->is_array() || size->size() != 2)
    return Error{"\"image_size\" must be [width, height]"};
  int dims[2] = {0, 0};
  for (int i = 0; i < 2; ++i) {
    const auto& v = (*size)[i];
    if (!v.is_number_unsigned() || v.get<uint64_t>() == 0 || v.get<uint64_t>() > static_cast<uint64_t>(INT_MAX))
      return Error{"\"image_size\" must be two positive integers"};
    dims[i] = static_cast<int>(v.get<uint64_t>());
  }
  meta.width = dims[0];
  meta.height = dims[1];

  const double px_per_mm = 1000.0 / meta.pixel_size_um;
  meta.mm_to_px = {px_per_mm, 0.0, 0.0, px_per_mm};
  const auto odometry = j.find("odometry");
  if (odometry != j.end()) {
    if (!odometry->is_object()) return Error{"\"odometry\" must be an object"};
    const auto m = odometry->find("mm_to_px");
    if (m != odometry->end()) {
      const char* kShape = "\"odometry.mm_to_px\" must be a 2x2 array of finite numbers";
      if (!m->is_array() || m->size() != 2) return Error{kShape};
      for (int r = 0; r < 2; ++r) {
        const auto& row = (*m)[r];
        if (!row.is_array() || row.size() != 2) return Error{kShape};
        for (int c = 0; c < 2; ++c) {
          if (!row[c].is_number() || !std::isfinite(row[c].get<double>())) return Error{kShape};
          meta.mm_to_px[2 * r + c] = row[c].get<double>();
        }
      }
    }
  }
  return meta;
}

// ---------------------------------------------------------------------------
// The parts of LoadScan

// Reads frames.csv rows into scan->frames; line_of_frame receives the
// frames.csv line of each kept frame (for later issues about it).
void LoadFrames(LineReader& reader, Scan* scan, std::vector<int>* line_of_frame) {
  IssueSink issues(&scan->issues, "frames.csv");
  const fs::path frames_dir = scan->dir / "frames";
  std::error_code ec;
  const bool frames_dir_ok = fs::is_directory(frames_dir, ec);
  if (!frames_dir_ok) scan->issues.push_back({"frames", 0, "directory missing; no frame can be loaded"});

  bool have_previous = false;
  int previous_index = 0;
  int64_t previous_ts = 0;
  ForEachCsvRow(reader, kFramesHeader, issues, [&](int line, std::string_view text) {
    std::string_view f[3];
    const size_t n = SplitFields(text, f, 3);
    if (n != 3) return issues.Add(line, "expected 3 columns (index,timestamp_ns,file), got " + std::to_string(n));
    FrameEntry entry;
    if (!ParseFrameIndex(f[0], &entry.index))
      return issues.Add(line, "index " + Printable(f[0]) + " is not " + FrameIndexRule());
    if (!ParseInt64(f[1], &entry.timestamp_ns))
      return issues.Add(line, "timestamp_ns " + Printable(f[1]) + " is not an integer");
    if (have_previous && entry.index == previous_index)
      return issues.Add(line, "duplicate index " + std::to_string(entry.index));
    if (have_previous && entry.index < previous_index)
      return issues.Add(line, "index " + std::to_string(entry.index) + " not increasing (previous " +
                                  std::to_string(previous_index) + ")");
    if (have_previous && entry.timestamp_ns <= previous_ts)
      return issues.Add(line, "timestamp_ns " + std::to_string(entry.timestamp_ns) + " not increasing (previous " +
                                  std::to_string(previous_ts) + ")");
    // The row is in order; later rows are checked against it even if its file is bad.
    have_previous = true;
    previous_index = entry.index;
    previous_ts = entry.timestamp_ns;

    const auto resolved = ResolveInside(frames_dir, f[2]);
    if (!resolved) return issues.Add(line, "file " + Printable(f[2]) + ": " + resolved.error().message);
    if (!frames_dir_ok) return;  // reported once above
    std::error_code status_ec;
    const auto status = fs::status(*resolved, status_ec);
    if (!fs::exists(status))
      return issues.Add(line, "frame file frames/" + std::string(f[2]) + " does not exist");
    if (!fs::is_regular_file(status))
      return issues.Add(line, "frame file frames/" + std::string(f[2]) + " is not a regular file");
    entry.file = std::string(f[2]);
    scan->frames.push_back(std::move(entry));
    line_of_frame->push_back(line);
  });
}

// Appends the samples of one file to scan->positions, keeping them strictly
// time-ordered and at most `max_samples` in all: the file size bounds alone
// would let a 4 GiB can.log hold ~10^8 samples (2.4 GB). Samples out of order
// or beyond the bound are reported and left out.
class PositionAppender {
 public:
  PositionAppender(std::vector<PositionSample>* positions, IssueSink* issues, size_t max_samples)
      : positions_(positions), issues_(issues), max_samples_(max_samples) {}

  void Add(int line, const PositionSample& p) {
    if (!positions_->empty() && p.timestamp_ns <= positions_->back().timestamp_ns) {
      issues_->Add(line, "timestamp_ns " + std::to_string(p.timestamp_ns) + " not increasing (previous " +
                             std::to_string(positions_->back().timestamp_ns) + "); row left out");
      return;
    }
    if (positions_->size() >= max_samples_) {
      if (!capped_)
        issues_->Add(line, "more than " + std::to_string(max_samples_) +
                               " position samples; this and all later samples are left out");
      capped_ = true;
      return;
    }
    positions_->push_back(p);
  }

 private:
  std::vector<PositionSample>* positions_;
  IssueSink* issues_;
  size_t max_samples_;
  bool capped_ = false;
};

void LoadPositionsCsv(const fs::path& path, size_t max_samples, Scan* scan) {
  IssueSink issues(&scan->issues, "positions.csv");
  PositionAppender positions(&scan->positions, &issues, max_samples);
  auto opened = scan_detail::OpenRegularFile(path, kMaxCsvBytes);
  if (!opened) return issues.Add(0, opened.error().message);
  LineReader reader(std::move(opened->file));
  ForEachCsvRow(reader, kPositionsHeader, issues, [&](int line, std::string_view text) {
    std::string_view f[3];
    const size_t n = SplitFields(text, f, 3);
    if (n != 3) return issues.Add(line, "expected 3 columns (timestamp_ns,x_mm,y_mm), got " + std::to_string(n));
    PositionSample p;
    if (!ParseInt64(f[0], &p.timestamp_ns))
      return issues.Add(line, "timestamp_ns " + Printable(f[0]) + " is not an integer");
    if (!ParseFiniteDouble(f[1], &p.x_mm)) return issues.Add(line, "x_mm " + Printable(f[1]) + " is not a finite number");
    if (!ParseFiniteDouble(f[2], &p.y_mm)) return issues.Add(line, "y_mm " + Printable(f[2]) + " is not a finite number");
    positions.Add(line, p);
  });
}

// The decoder for can.log: from gantry.dbc when present, else the default
// layout. nullopt (with an issue) when gantry.dbc is present but unusable:
// positions are then not guessed from another layout.
std::optional<PositionDecoder> MakePositionDecoder(const fs::path& dir, std::vector<ScanIssue>* issues) {
  const fs::path dbc_path = dir / "gantry.dbc";
  std::error_code ec;
  if (!fs::exists(dbc_path, ec)) return PositionDecoder();
  const char* kConsequence = "; can.log positions not decoded";
  auto text = ReadSmallFile(dbc_path, kMaxDbcBytes);
  if (!text) {
    issues->push_back({"gantry.dbc", 0, text.error().message + kConsequence});
    return std::nullopt;
  }
  auto parsed = scan_detail::ParseDbcText(*text);
  if (auto* err = std::get_if<scan_detail::DbcParseError>(&parsed)) {
    issues->push_back({"gantry.dbc", err->line, err->what + kConsequence});
    return std::nullopt;
  }
  auto decoder = PositionDecoder::FromDbc(std::get<Dbc>(parsed));
  if (!decoder) {
    issues->push_back({"gantry.dbc", 0, decoder.error().message + kConsequence});
    return std::nullopt;
  }
  return *decoder;
}

void LoadCanLog(const fs::path& dir, size_t max_samples, Scan* scan) {
  const std::optional<PositionDecoder> decoder = MakePositionDecoder(dir, &scan->issues);
  IssueSink issues(&scan->issues, "can.log");
  PositionAppender positions(&scan->positions, &issues, max_samples);
  auto opened = scan_detail::OpenRegularFile(dir / "can.log", kMaxCanLogBytes);
  if (!opened) return issues.Add(0, opened.error().message);
  LineReader reader(std::move(opened->file));
  CanLogStats& stats = scan->can;
  stats.bad_lines += ForEachLine(reader, issues, [&](int line, std::string_view text) {
    const auto frame = ParseCandumpLine(text);
    if (!frame) {
      ++stats.bad_lines;
      return issues.Add(line, frame.error().message);
    }
    ++stats.frames;
    if (frame->error) {
      ++stats.error_frames;
      return;
    }
    if (!decoder) return;
    const auto position = decoder->Decode(*frame);
    if (!position) {
      if (frame->id == decoder->id() && frame->extended == decoder->extended() && !frame->rtr)
        issues.Add(line, "position message with " + std::to_string(frame->len) + " data bytes is too short");
      return;
    }
    ++stats.position_reports;
    const PositionSample p{frame->timestamp_ns, (*position)[0], (*position)[1]};
    positions.Add(line, p);
  });
}

// Fills frame_position_mm by linear interpolation; frames outside the span
// of the samples get no position and an issue.
void InterpolateFramePositions(const std::vector<int>& line_of_frame, const std::string& source, Scan* scan) {
  scan->frame_position_mm.assign(scan->frames.size(), std::nullopt);
  if (scan->frames.empty()) return;
  const auto& pos = scan->positions;
  if (pos.empty()) {
    scan->issues.push_back({source, 0, "no valid position samples; no frame has a position"});
    return;
  }
  IssueSink issues(&scan->issues, "frames.csv");
  const int64_t first = pos.front().timestamp_ns, last = pos.back().timestamp_ns;
  for (size_t k = 0; k < scan->frames.size(); ++k) {
    const int64_t t = scan->frames[k].timestamp_ns;
    if (t < first || t > last) {
      issues.Add(line_of_frame[k], "frame " + std::to_string(scan->frames[k].index) + " at " + std::to_string(t) +
                                       " ns is outside the position time span [" + std::to_string(first) + ", " +
                                       std::to_string(last) + "]; it has no position");
      continue;
    }
    scan->frame_position_mm[k] = InterpolatePosition(pos, t);
  }
}

// The rows of a pose file (truth.csv, poses.csv: index,a,b,tx,c,d,ty, indices
// increasing). Bad rows are reported and left out. False when the header is
// wrong (reported too): then the file is ignored.
bool ReadPoseRows(LineReader& reader, IssueSink& issues, std::vector<std::pair<int, Affine2>>* rows) {
  return ForEachCsvRow(reader, kTruthHeader, issues, [&](int line, std::string_view text) {
    std::string_view f[7];
    const size_t n = SplitFields(text, f, 7);
    if (n != 7) return issues.Add(line, "expected 7 columns (index,a,b,tx,c,d,ty), got " + std::to_string(n));
    int index = 0;
    if (!ParseFrameIndex(f[0], &index)) return issues.Add(line, "index " + Printable(f[0]) + " is not " + FrameIndexRule());
    std::array<double, 6> p{};
    for (int i = 0; i < 6; ++i)
      if (!ParseFiniteDouble(f[i + 1], &p[i]))
        return issues.Add(line, "value " + Printable(f[i + 1]) + " is not a finite number");
    if (!rows->empty() && index <= rows->back().first)
      return issues.Add(line, "index " + std::to_string(index) + " not increasing (previous " +
                                  std::to_string(rows->back().first) + ")");
    const Affine2 pose = Affine2::FromArray(p);
    if (!(std::abs(pose.Determinant()) > 1e-9)) return issues.Add(line, "singular pose (determinant 0)");
    rows->emplace_back(index, pose);
  });
}

void LoadTruth(const fs::path& path, Scan* scan) {
  IssueSink issues(&scan->issues, "truth.csv");
  auto opened = scan_detail::OpenRegularFile(path, kMaxCsvBytes);
  if (!opened) return issues.Add(0, opened.error().message);
  LineReader reader(std::move(opened->file));
  std::vector<std::pair<int, Affine2>> rows;
  const bool header_ok = ReadPoseRows(reader, issues, &rows);
  if (!header_ok) return;
  scan->has_truth = true;
  size_t size = rows.empty() ? 0 : static_cast<size_t>(rows.back().first) + 1;
  if (!scan->frames.empty()) size = std::max(size, static_cast<size_t>(scan->frames.back().index) + 1);
  scan->truth.assign(size, Affine2::Identity());
  std::vector<bool> have_row(size, false);
  for (const auto& [index, pose] : rows) {
    scan->truth[index] = pose;
    have_row[index] = true;
  }
  for (const auto& frame : scan->frames)
    if (!have_row[frame.index])
      issues.Add(0, "no row for frame " + std::to_string(frame.index) + "; identity used");
}

// ---------------------------------------------------------------------------
// Images

std::string OneLine(std::string s) {
  std::replace(s.begin(), s.end(), '\n', ' ');
  while (!s.empty() && s.back() == ' ') s.pop_back();
  return s;
}

// Reads <scan>/<subdir>/<file of frames[k]> after checking its header.
Result<cv::Mat> LoadCheckedImage(const Scan& scan, size_t k, const char* subdir, bool eight_bit_only,
                                 const ImageLimits& limits) {
  if (k >= scan.frames.size())
    return Error{"frame " + std::to_string(k) + " out of range (scan has " + std::to_string(scan.frames.size()) +
                 " frames)"};
  const std::string& file = scan.frames[k].file;
  const fs::path root = scan.dir / subdir;
  const std::string name = (root / file).string();

  const auto resolved = ResolveInside(root, file);
  if (!resolved) return Error::At(name, 0, resolved.error().message);
  std::error_code ec;
  if (!fs::exists(*resolved, ec)) return Error::At(name, 0, "file does not exist");

  const auto header = scan_detail::ProbeImageHeader(*resolved, name, kMaxImageFileBytes);
  if (!header) return header.error();
  const std::string header_size = std::to_string(header->width) + "x" + std::to_string(header->height);
  if (header->width > limits.max_width || header->height > limits.max_height)
    return Error::At(name, 0, "header says " + header_size + ", above the limit of " +
                                  std::to_string(limits.max_width) + "x" + std::to_string(limits.max_height));
  if (header->width != scan.meta.width || header->height != scan.meta.height)
    return Error::At(name, 0, "header says " + header_size + " but scan.json image_size is " +
                                  std::to_string(scan.meta.width) + "x" + std::to_string(scan.meta.height));
  if (header->format == scan_detail::ImageHeader::Format::kPng && header->png_colour_type != 0)
    return Error::At(name, 0, "PNG colour type " + std::to_string(header->png_colour_type) +
                                  " is not grayscale (type 0)");
  if (header->samples_per_pixel != 1)
    return Error::At(name, 0, std::to_string(header->samples_per_pixel) + " samples per pixel, expected 1");
  const bool depth_ok = header->bits_per_sample == 8 || (!eight_bit_only && header->bits_per_sample == 16);
  if (!depth_ok)
    return Error::At(name, 0, std::to_string(header->bits_per_sample) + " bits per sample, expected " +
                                  (eight_bit_only ? "8" : "8 or 16"));

  cv::Mat image;
  if (header->format == scan_detail::ImageHeader::Format::kPng) {
    // The fast path (png_decode.h); anything it does not decode completely
    // goes to OpenCV below, which reports its own errors.
    if (auto opened = scan_detail::OpenRegularFile(*resolved, kMaxImageFileBytes); opened) {
      std::vector<uint8_t> bytes(opened->size_bytes);
      if (std::fread(bytes.data(), 1, bytes.size(), opened->file.get()) == bytes.size() &&
          DecodeGrayPng(bytes, &image) != PngDecode::kDecoded)
        image.release();
    }
  }
  if (image.empty()) try {
    image = cv::imread(resolved->string(), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception& e) {
    return Error::At(name, 0, "decoder failed: " + OneLine(e.what()));
  } catch (const std::exception& e) {
    return Error::At(name, 0, std::string("decoder failed: ") + e.what());
  }
  if (image.empty()) return Error::At(name, 0, "cannot decode (corrupt or truncated image)");
  const int expected_depth = header->bits_per_sample == 16 ? CV_16U : CV_8U;
  if (image.channels() != 1 || image.depth() != expected_depth)
    return Error::At(name, 0, "decoded to " + std::to_string(image.channels()) + " channels of depth " +
                                  std::to_string(image.depth()) + ", expected one " +
                                  std::to_string(header->bits_per_sample) + "-bit channel");
  if (image.cols != scan.meta.width || image.rows != scan.meta.height)
    return Error::At(name, 0, "decoded size differs from the header");
  return image;
}

// ---------------------------------------------------------------------------
// Writing


Result<FilePtr> CreateTextFile(const fs::path& path, std::string_view header) {
  FilePtr f(std::fopen(path.c_str(), "wxe"));  // x: never append to an existing file
  if (!f) return WriteError(path, "cannot create", errno);
  if (!header.empty()) {
    if (std::fwrite(header.data(), 1, header.size(), f.get()) != header.size() || std::fputc('\n', f.get()) == EOF ||
        std::fflush(f.get()) != 0)
      return WriteError(path, "write", errno);
  }
  return f;
}

// Appends one line and flushes it. A failed write (a full disk mid-line)
// takes the file back to where it was and drops what stdio still buffers, so
// the file never ends in a partial row, not even when it is closed later.
// Every line is flushed, so the stdio buffer is empty between calls and
// ftello is the file's length.
Status AppendLine(std::FILE* f, const fs::path& path, std::string_view line) {
  const off_t before = ::ftello(f);
  if (std::fwrite(line.data(), 1, line.size(), f) != line.size() || std::fputc('\n', f) == EOF ||
      std::fflush(f) != 0) {
    const int e = errno;
    ::__fpurge(f);
    if (before >= 0 && ::ftruncate(::fileno(f), before) == 0) (void)::fseeko(f, before, SEEK_SET);
    std::clearerr(f);
    return WriteError(path, "write", e);
  }
  return Status::Ok();
}

Status SyncAndClose(FilePtr* file, const fs::path& path) {
  if (!*file) return Status::Ok();
  std::FILE* f = file->release();
  int err = 0;
  if (std::fflush(f) != 0) err = errno;
  if (!err && ::fsync(::fileno(f)) != 0) err = errno;
  if (std::fclose(f) != 0 && !err) err = errno;
  if (err) return WriteError(path, "cannot flush and close", err);
  return Status::Ok();
}

std::string_view AsBytes(const std::vector<uchar>& v) {
  return std::string_view(reinterpret_cast<const char*>(v.data()), v.size());
}

Result<std::vector<uchar>> EncodePng(const cv::Mat& image) {
  std::vector<uchar> png;
  try {
    if (!cv::imencode(".png", image, png)) return Error{"PNG encoder failed"};
  } catch (const cv::Exception& e) {
    return Error{"PNG encoder failed: " + OneLine(e.what())};
  }
  return png;
}

std::optional<std::string> CheckMeta(const ScanMeta& meta) {
  if (!std::isfinite(meta.pixel_size_um) || meta.pixel_size_um <= 0) return "pixel_size_um must be > 0";
  if (meta.width <= 0 || meta.height <= 0) return "image size must be positive";
  for (double v : meta.mm_to_px)
    if (!std::isfinite(v)) return "mm_to_px must be finite";
  return std::nullopt;
}

// "<name>.partial" -> "<name>"; nullopt when `dir` does not end in the suffix.
std::optional<fs::path> WithoutPartialSuffix(const fs::path& dir) {
  const std::string name = dir.filename().string();
  if (name.size() <= kPartialSuffix.size() || !name.ends_with(kPartialSuffix)) return std::nullopt;
  return dir.parent_path() / name.substr(0, name.size() - kPartialSuffix.size());
}

// rename(2) that never replaces `to` (rename(2) itself replaces an empty directory).
Status RenameNoReplace(const fs::path& from, const fs::path& to) {
  if (::renameat2(AT_FDCWD, from.c_str(), AT_FDCWD, to.c_str(), RENAME_NOREPLACE) == 0) return Status::Ok();
  if (errno == EEXIST) return Error::At(to.string(), 0, "already exists; scan left at " + from.string());
  if (errno != EINVAL && errno != ENOSYS) return WriteError(to, "cannot rename " + from.string(), errno);
  // Filesystem without RENAME_NOREPLACE: check, then rename.
  std::error_code ec;
  if (fs::exists(to, ec)) return Error::At(to.string(), 0, "already exists; scan left at " + from.string());
  if (::rename(from.c_str(), to.c_str()) != 0) return WriteError(to, "cannot rename " + from.string(), errno);
  return Status::Ok();
}

}  // namespace

// ---------------------------------------------------------------------------
// Public: reading

std::string ScanIssue::ToString() const {
  if (line > 0) return file + ":" + std::to_string(line) + ": " + message;
  return file + ": " + message;
}

std::optional<std::array<double, 2>> InterpolatePosition(const std::vector<PositionSample>& pos, int64_t t) {
  if (pos.empty() || t < pos.front().timestamp_ns || t > pos.back().timestamp_ns) return std::nullopt;
  const auto hi = std::lower_bound(pos.begin(), pos.end(), t,
                                   [](const PositionSample& p, int64_t ts) { return p.timestamp_ns < ts; });
  if (hi->timestamp_ns == t) return std::array<double, 2>{hi->x_mm, hi->y_mm};
  const auto lo = hi - 1;
  // Unsigned differences: exact even when the int64 difference would overflow.
  const double span = static_cast<double>(static_cast<uint64_t>(hi->timestamp_ns) - static_cast<uint64_t>(lo->timestamp_ns));
  const double w = static_cast<double>(static_cast<uint64_t>(t) - static_cast<uint64_t>(lo->timestamp_ns)) / span;
  return std::array<double, 2>{lo->x_mm + w * (hi->x_mm - lo->x_mm), lo->y_mm + w * (hi->y_mm - lo->y_mm)};
}

PositionSample RoundedAsRecorded(const PositionSample& p) {
  char x[64], y[64];
  std::snprintf(x, sizeof x, "%.6f", p.x_mm);
  std::snprintf(y, sizeof y, "%.6f", p.y_mm);
  return {p.timestamp_ns, std::strtod(x, nullptr), std::strtod(y, nullptr)};
}

std::optional<std::array<double, 2>> Scan::OdometryPx(size_t k) const {
  if (k >= frame_position_mm.size() || !frame_position_mm[k]) return std::nullopt;
  const auto& p = *frame_position_mm[k];
  const auto& m = meta.mm_to_px;
  return std::array<double, 2>{m[0] * p[0] + m[1] * p[1], m[2] * p[0] + m[3] * p[1]};
}

Result<Scan> LoadScan(const fs::path& dir) { return scan_detail::LoadScanBounded(dir, scan_detail::ScanReadBounds()); }

Result<Scan> scan_detail::LoadScanBounded(const fs::path& dir, const ScanReadBounds& bounds) {
  Scan scan;
  scan.dir = dir;

  const fs::path json_path = dir / "scan.json";
  auto json_text = ReadSmallFile(json_path, kMaxJsonBytes);
  if (!json_text) return Error::At(json_path.string(), 0, json_text.error().message);
  auto meta = ParseMeta(*json_text);
  if (!meta) return Error::At(json_path.string(), 0, meta.error().message);
  scan.meta = *meta;

  const fs::path frames_csv = dir / "frames.csv";
  auto opened = scan_detail::OpenRegularFile(frames_csv, kMaxCsvBytes);
  if (!opened) return Error::At(frames_csv.string(), 0, opened.error().message);
  LineReader frames_reader(std::move(opened->file));
  std::vector<int> line_of_frame;
  LoadFrames(frames_reader, &scan, &line_of_frame);

  std::error_code ec;
  std::string position_source;
  if (fs::exists(dir / "positions.csv", ec)) {
    position_source = "positions.csv";
    LoadPositionsCsv(dir / "positions.csv", bounds.max_position_samples, &scan);
  } else if (fs::exists(dir / "can.log", ec)) {
    position_source = "can.log";
    LoadCanLog(dir, bounds.max_position_samples, &scan);
  } else {
    scan.issues.push_back({"positions.csv", 0, "neither positions.csv nor can.log exists; no frame has a position"});
  }
  if (!position_source.empty()) {
    InterpolateFramePositions(line_of_frame, position_source, &scan);
  } else {
    scan.frame_position_mm.assign(scan.frames.size(), std::nullopt);
  }

  if (fs::exists(dir / "truth.csv", ec)) LoadTruth(dir / "truth.csv", &scan);
  scan.has_heatmaps = fs::is_directory(dir / "heatmaps", ec);
  return scan;
}

Result<cv::Mat> LoadFrameImage(const Scan& scan, size_t k, const ImageLimits& limits) {
  return LoadCheckedImage(scan, k, "frames", /*eight_bit_only=*/false, limits);
}

Result<cv::Mat> LoadHeatmap(const Scan& scan, size_t k, const ImageLimits& limits) {
  return LoadCheckedImage(scan, k, "heatmaps", /*eight_bit_only=*/true, limits);
}

Result<PoseTable> ReadPoseCsv(const fs::path& path) {
  auto opened = scan_detail::OpenRegularFile(path, kMaxCsvBytes);
  if (!opened) return Error::At(path.string(), 0, opened.error().message);
  PoseTable table;
  std::vector<std::pair<int, Affine2>> rows;
  bool header_ok = false;
  {
    IssueSink issues(&table.issues, path.string());
    LineReader reader(std::move(opened->file));
    header_ok = ReadPoseRows(reader, issues, &rows);
  }
  if (!header_ok) return Error{table.issues.back().ToString()};
  table.poses.resize(rows.empty() ? 0 : static_cast<size_t>(rows.back().first) + 1);
  for (const auto& [index, pose] : rows) table.poses[index] = pose;
  return table;
}

// ---------------------------------------------------------------------------
// Public: writing

struct ScanWriter::Impl {
  fs::path dir;
  ScanMeta meta;
  FilePtr frames_csv, positions_csv, can_log;
  bool heatmaps_created = false;
  bool finished = false;
  int64_t position_rows = 0;
  std::optional<int> last_index;
  std::optional<int64_t> last_frame_ns, last_position_ns;

  Status CheckOpen() const {
    if (finished) return Error::At(dir.string(), 0, "scan writer already finished");
    return Status::Ok();
  }
};

ScanWriter::ScanWriter(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
ScanWriter::ScanWriter(ScanWriter&&) noexcept = default;
ScanWriter& ScanWriter::operator=(ScanWriter&&) noexcept = default;
ScanWriter::~ScanWriter() = default;  // closes open files; an unfinished ".partial" stays partial

const fs::path& ScanWriter::dir() const { return impl_->dir; }

Result<ScanWriter> ScanWriter::Create(const fs::path& dir_in, const ScanMeta& meta) {
  fs::path dir = dir_in.lexically_normal();
  if (!dir.has_filename()) dir = dir.parent_path();  // "scan/" -> "scan"
  if (dir.empty()) return Error{"scan writer: empty directory name"};
  if (auto err = CheckMeta(meta)) return Error::At(dir.string(), 0, "invalid scan metadata: " + *err);
  if (const auto final_dir = WithoutPartialSuffix(dir)) {
    std::error_code ec;
    if (fs::exists(*final_dir, ec)) return Error::At(final_dir->string(), 0, "already exists");
  }
  std::error_code ec;
  if (fs::exists(dir, ec) && !(fs::is_directory(dir, ec) && fs::is_empty(dir, ec)))
    return Error::At(dir.string(), 0, "already exists and is not an empty directory");
  fs::create_directories(dir / "frames", ec);
  if (ec) return Error::At((dir / "frames").string(), 0, "cannot create: " + ec.message());

  nlohmann::ordered_json j;
  j["format"] = kScanFormat;
  j["scan_id"] = meta.scan_id;
  j["robot"] = meta.robot;
  j["side"] = meta.side;
  j["pixel_size_um"] = meta.pixel_size_um;
  j["image_size"] = {meta.width, meta.height};
  j["odometry"]["mm_to_px"] = {{meta.mm_to_px[0], meta.mm_to_px[1]}, {meta.mm_to_px[2], meta.mm_to_px[3]}};
  std::string json_text;
  try {
    json_text = j.dump(2) + "\n";
  } catch (const nlohmann::json::exception& e) {
    return Error::At((dir / "scan.json").string(), 0, std::string("cannot serialise: ") + e.what());
  }
  if (Status s = WriteFileAtomically(dir / "scan.json", json_text); !s) return s.error();

  auto impl = std::make_unique<Impl>();
  impl->dir = dir;
  impl->meta = meta;
  auto frames = CreateTextFile(dir / "frames.csv", kFramesHeader);
  if (!frames) return frames.error();
  impl->frames_csv = std::move(*frames);
  auto positions = CreateTextFile(dir / "positions.csv", kPositionsHeader);
  if (!positions) return positions.error();
  impl->positions_csv = std::move(*positions);
  return ScanWriter(std::move(impl));
}

Status ScanWriter::AddFrame(int index, int64_t timestamp_ns, const cv::Mat& image, const cv::Mat& heatmap) {
  Impl& w = *impl_;
  if (Status s = w.CheckOpen(); !s) return s;
  const std::string where = (w.dir / "frames.csv").string();
  if (index < 0 || index > kMaxFrameIndex) return Error::At(where, 0, "frame index " + std::to_string(index) + " is not " + FrameIndexRule());
  if (w.last_index && index <= *w.last_index)
    return Error::At(where, 0, "frame index " + std::to_string(index) + " not increasing");
  if (w.last_frame_ns && timestamp_ns <= *w.last_frame_ns)
    return Error::At(where, 0, "frame timestamp " + std::to_string(timestamp_ns) + " not increasing");
  if (image.type() != CV_8UC1 && image.type() != CV_16UC1)
    return Error::At(where, 0, "frame " + std::to_string(index) + " must be CV_8UC1 or CV_16UC1");
  if (image.cols != w.meta.width || image.rows != w.meta.height)
    return Error::At(where, 0, "frame " + std::to_string(index) + " is " + std::to_string(image.cols) + "x" +
                                   std::to_string(image.rows) + ", scan is " + std::to_string(w.meta.width) + "x" +
                                   std::to_string(w.meta.height));
  if (!heatmap.empty() && (heatmap.type() != CV_8UC1 || heatmap.size() != image.size()))
    return Error::At(where, 0, "heatmap of frame " + std::to_string(index) + " must be CV_8UC1 of the frame size");

  char name[32];
  std::snprintf(name, sizeof name, "frame_%06d.png", index);
  auto png = EncodePng(image);
  if (!png) return Error::At((w.dir / "frames" / name).string(), 0, png.error().message);
  if (Status s = WriteFileAtomically(w.dir / "frames" / name, AsBytes(*png), {.sync = false}); !s) return s;
  if (!heatmap.empty()) {
    const fs::path heatmaps = w.dir / "heatmaps";
    if (!w.heatmaps_created) {
      std::error_code ec;
      fs::create_directories(heatmaps, ec);
      if (ec) return Error::At(heatmaps.string(), 0, "cannot create: " + ec.message());
      w.heatmaps_created = true;
    }
    auto heat_png = EncodePng(heatmap);
    if (!heat_png) return Error::At((heatmaps / name).string(), 0, heat_png.error().message);
    if (Status s = WriteFileAtomically(heatmaps / name, AsBytes(*heat_png), {.sync = false}); !s) return s;
  }
  // The row goes in only after its images are complete.
  char row[96];
  std::snprintf(row, sizeof row, "%d,%lld,%s", index, static_cast<long long>(timestamp_ns), name);
  if (Status s = AppendLine(w.frames_csv.get(), w.dir / "frames.csv", row); !s) return s;
  w.last_index = index;
  w.last_frame_ns = timestamp_ns;
  return Status::Ok();
}

Status ScanWriter::AddPosition(const PositionSample& p) {
  Impl& w = *impl_;
  if (Status s = w.CheckOpen(); !s) return s;
  const fs::path path = w.dir / "positions.csv";
  if (!std::isfinite(p.x_mm) || !std::isfinite(p.y_mm)) return Error::At(path.string(), 0, "position must be finite");
  if (w.last_position_ns && p.timestamp_ns <= *w.last_position_ns)
    return Error::At(path.string(), 0, "position timestamp " + std::to_string(p.timestamp_ns) + " not increasing");
  char row[128];
  // 1e-6 mm (1 nm) resolution; far below any gantry's repeatability.
  std::snprintf(row, sizeof row, "%lld,%.6f,%.6f", static_cast<long long>(p.timestamp_ns), p.x_mm, p.y_mm);
  if (Status s = AppendLine(w.positions_csv.get(), path, row); !s) return s;
  w.last_position_ns = p.timestamp_ns;
  ++w.position_rows;
  return Status::Ok();
}

Status ScanWriter::AddCanLogLine(const std::string& line) {
  Impl& w = *impl_;
  if (Status s = w.CheckOpen(); !s) return s;
  const fs::path path = w.dir / "can.log";
  if (line.find_first_of("\r\n") != std::string::npos) return Error::At(path.string(), 0, "CAN log line contains a line break");
  if (line.size() > kMaxLineChars) return Error::At(path.string(), 0, "CAN log line too long");
  if (!w.can_log) {
    auto f = CreateTextFile(path, "");
    if (!f) return f.error();
    w.can_log = std::move(*f);
  }
  return AppendLine(w.can_log.get(), path, line);
}

Status ScanWriter::WriteTruth(const std::vector<Affine2>& truth) {
  Impl& w = *impl_;
  if (Status s = w.CheckOpen(); !s) return s;
  const fs::path path = w.dir / "truth.csv";
  std::string text(kTruthHeader);
  text += '\n';
  char row[256];
  for (size_t i = 0; i < truth.size(); ++i) {
    const Affine2& t = truth[i];
    for (double v : t.ToArray())
      if (!std::isfinite(v)) return Error::At(path.string(), 0, "pose of frame " + std::to_string(i) + " is not finite");
    // %.17g round-trips the linear part exactly; %.9f is far below a pixel.
    std::snprintf(row, sizeof row, "%zu,%.17g,%.17g,%.9f,%.17g,%.17g,%.9f\n", i, t.a, t.b, t.tx, t.c, t.d, t.ty);
    text += row;
  }
  return WriteFileAtomically(path, text);
}

Result<fs::path> ScanWriter::Finish() {
  Impl& w = *impl_;
  if (Status s = w.CheckOpen(); !s) return s.error();
  w.finished = true;
  const bool wrote_can_log = static_cast<bool>(w.can_log);
  for (auto [file, name] : {std::pair{&w.frames_csv, "frames.csv"}, std::pair{&w.positions_csv, "positions.csv"},
                            std::pair{&w.can_log, "can.log"}}) {
    if (Status s = SyncAndClose(file, w.dir / name); !s) return s.error();
  }
  // A header-only positions.csv would hide can.log from the reader.
  if (w.position_rows == 0 && wrote_can_log) {
    if (::unlink((w.dir / "positions.csv").c_str()) != 0) return WriteError(w.dir / "positions.csv", "cannot remove", errno);
  }
  if (Status s = SyncDirectory(w.dir / "frames"); !s) return s.error();
  if (w.heatmaps_created)
    if (Status s = SyncDirectory(w.dir / "heatmaps"); !s) return s.error();
  if (Status s = SyncDirectory(w.dir); !s) return s.error();

  if (const auto final_dir = WithoutPartialSuffix(w.dir)) {
    if (Status s = RenameNoReplace(w.dir, *final_dir); !s) return s.error();
    w.dir = *final_dir;
    const fs::path parent = w.dir.has_parent_path() ? w.dir.parent_path() : fs::path(".");
    if (Status s = SyncDirectory(parent); !s) return s.error();
  }
  return w.dir;
}

}  // namespace combwatch
