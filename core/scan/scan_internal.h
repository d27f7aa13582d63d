// Private to core/scan: helpers shared by scan.cc, can.cc and image_header.cc.
#pragma once

#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <string>
#include <string_view>
#include <variant>

#include "core/result.h"
#include "core/scan/can.h"
#include "core/scan/scan.h"

namespace combwatch::scan_detail {

// Untrusted text made safe for a one-line message: quoted, non-printable
// bytes replaced by '?', cut after `max_chars`.
std::string Printable(std::string_view text, size_t max_chars = 60);

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};
using FilePtr = std::unique_ptr<std::FILE, FileCloser>;

struct OpenedFile {
  FilePtr file;
  uint64_t size_bytes = 0;
};

// Opens a regular file for reading (never blocks on a FIFO or device) and
// refuses one larger than `max_bytes`. The error message does not name the file.
Result<OpenedFile> OpenRegularFile(const std::filesystem::path& path, uint64_t max_bytes);

// The DBC parser with its error split into line and message, so LoadScan can
// turn a DBC defect into a ScanIssue {file, line}.
struct DbcParseError {
  int line = 0;  // 1-based
  std::string what;
};
std::variant<Dbc, DbcParseError> ParseDbcText(std::string_view text);

// Bounds of LoadScan that are too large to reach in a unit test; LoadScan
// uses the defaults, tests call LoadScanBounded with small ones.
struct ScanReadBounds {
  // Position samples kept from positions.csv or can.log (24 bytes each, so
  // 240 MB; at a 1 kHz report rate 2.7 hours of scanning).
  size_t max_position_samples = 10'000'000;
};
Result<Scan> LoadScanBounded(const std::filesystem::path& dir, const ScanReadBounds& bounds);

}  // namespace combwatch::scan_detail
