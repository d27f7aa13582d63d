// The daemon's /scans/ pages beside /metrics (docs/report.md): the reports it
// writes after each scan, read-only.
//
//   /scans          301 to /scans/
//   /scans/         an index of the reports, newest first: scan id (a link),
//                   end time, frames, success, correction median and the
//                   health verdict the history recorded for it
//   /scans/?at=MS   302 to the report of the scan whose figures the daemon
//                   exported at Unix time MS (milliseconds): the newest one
//                   published (diagnostics.json written) at or before it, the
//                   scan a dashboard panel showed at that moment (the Grafana
//                   data links); 404 when there is none
//   /scans/ID/...   the files of a report folder (index.html, uplot/,
//                   diagnostics.json); a folder answers with its index.html
//
// Nothing outside the reports folder can be reached: a target is resolved by
// http::ResolveTarget (percent-decoded, no "." / ".." / hidden segments, the
// canonical path with symlinks resolved must lie inside the folder), and
// every refusal answers 404 without saying why, so a probe learns nothing
// about the tree. A folder without index.html is not listed.
#pragma once

#include <filesystem>
#include <functional>
#include <optional>
#include <string>
#include <vector>

#include "diagnostics/history/history.h"
#include "diagnostics/metrics/metrics.h"

namespace combwatch {

inline constexpr const char* kReportsPrefix = "/scans";
inline constexpr int kReportIndexLimit = 500;  // newest reports listed

class ReportPages {
 public:
  // `root`: the state directory's diagnostics/ (one folder per scan).
  // `history`: the newest history rows (may be empty or fail: the index then
  // lists the folders by their time alone). Called once per index request.
  using HistoryRows = std::function<std::vector<ScanRecord>()>;
  ReportPages(std::filesystem::path root, HistoryRows history);

  // `target` as sent, beginning with kReportsPrefix.
  HttpPage operator()(const std::string& target) const;

  // The index page (tests read it).
  std::string IndexHtml() const;

 private:
  struct Entry {
    std::string id;
    int64_t time_ns = 0;               // the history's end time, else index.html's mtime
    int64_t published_ns = 0;          // diagnostics.json's mtime, else time_ns
    std::optional<ScanRecord> record;  // the history's row, when it has one
  };
  std::vector<Entry> Entries() const;  // newest first
  HttpPage ReportAt(const std::string& at_ms) const;

  std::filesystem::path root_;
  HistoryRows history_;
};

}  // namespace combwatch
