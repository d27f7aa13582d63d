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
inline constexpr const char* kMapsPrefix = "/maps";
inline constexpr int kReportIndexLimit = 500;  // newest reports listed

// The link to a map folder's viewer under kMapsPrefix ("/maps/ID/").
std::string MapLink(const std::string& folder);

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

// The daemon's /maps/ pages beside /scans/: the mapping jobs' folders and
// the rolling fused map (mapping.fuse_last), read-only, as `combwatch
// serve` shows one of them.
//
//   /maps           301 to /maps/
//   /maps/          an index of the map folders that have a viewer
//                   (index.html): the fused maps first, then newest first
//   /maps/ID/...    the files of a map folder (the Deep Zoom viewer and
//                   tiles, poses.csv, edges.csv, report.json); a folder
//                   answers with its index.html
//
// A folder still being written (ID.partial, and ID.old while a fused map is
// replaced) is neither listed nor served. Targets resolve as under /scans/:
// nothing outside the maps folder, every refusal a bare 404.
class MapPages {
 public:
  explicit MapPages(std::filesystem::path root);  // the state directory's maps/
  HttpPage operator()(const std::string& target) const;
  std::string IndexHtml() const;

 private:
  std::filesystem::path root_;
};

}  // namespace combwatch
