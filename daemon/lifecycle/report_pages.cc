#include "daemon/lifecycle/report_pages.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <optional>
#include <map>
#include <system_error>
#include <utility>

#include "core/clock.h"
#include "core/io/html.h"
#include "daemon/http/static_server.h"

namespace combwatch {
namespace fs = std::filesystem;

namespace {

HttpPage NotFound() {
  HttpPage page;
  page.status = 404;
  page.body = "no such report\n";
  return page;
}

// A path segment as a relative link: unreserved bytes as they are, others %XX.
std::string LinkSegment(const std::string& segment) {
  std::string out;
  for (const unsigned char c : segment) {
    if ((c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') || c == '-' || c == '_' ||
        c == '.' || c == '~') {
      out += char(c);
    } else {
      char hex[4];
      std::snprintf(hex, sizeof hex, "%%%02X", c);
      out += hex;
    }
  }
  return out;
}

// The value of `key` in a query string (percent-decoded, '+' a space), or
// nullopt (absent or malformed).
std::optional<std::string> QueryValue(const std::string& query, const std::string& key) {
  size_t start = 0;
  while (start <= query.size()) {
    const size_t amp = query.find('&', start);
    const std::string pair = query.substr(start, amp == std::string::npos ? std::string::npos : amp - start);
    const size_t eq = pair.find('=');
    if (pair.substr(0, eq) == key)
      return http::PercentDecode(eq == std::string::npos ? "" : std::string_view(pair).substr(eq + 1), true);
    if (amp == std::string::npos) break;
    start = amp + 1;
  }
  return std::nullopt;
}

int64_t FileTimeNs(const fs::path& file) {
  std::error_code ec;
  const auto t = fs::last_write_time(file, ec);
  if (ec) return 0;
  const auto system = std::chrono::file_clock::to_sys(t);
  return std::chrono::duration_cast<std::chrono::nanoseconds>(system.time_since_epoch()).count();
}

std::string Fixed(double v, int digits) {
  char buf[32];
  std::snprintf(buf, sizeof buf, "%.*f", digits, v);
  return buf;
}

// A 301 to `location` under `prefix`.
HttpPage Redirect(const std::string& location) {
  HttpPage page;
  page.status = 301;
  page.location = location;
  page.body = "see " + page.location + "\n";
  return page;
}

// A file of the folder `root` named by `rest` ("/ID/...", as sent, after the
// prefix): ResolveTarget's rules, every refusal a bare 404.
HttpPage FileUnder(const std::string& prefix, const fs::path& root_dir, const std::string& rest) {
  std::error_code ec;
  const fs::path root = fs::canonical(root_dir, ec);
  if (ec) return NotFound();
  const http::Route route = http::ResolveTarget(root, rest);
  if (route.status == 301) return Redirect(prefix + route.location);
  if (route.status != 200) return NotFound();  // 400, 403, 404 alike: nothing about the tree
  HttpPage page;
  page.file = route.file;
  page.content_type = std::string(http::ContentType(route.file));
  return page;
}

// An index page up to its heading: title, the shared table style and `css`.
std::string IndexHead(const std::string& title, const std::string& heading, const std::string& css) {
  return "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
         "<meta name=\"viewport\" content=\"width=device-width, initial-scale=1\">"
         "<title>" + title + "</title><style>"
         "body{font:14px system-ui,sans-serif;margin:1.5em;color:#222}"
         "table{border-collapse:collapse}td,th{padding:.25em .7em;border-bottom:1px solid #ddd;text-align:left}" +
         css + "</style></head><body>\n<h1>" + heading + "</h1>\n";
}

// A map folder that is being written: the worker's ID.partial, the fused
// map's ID.old while it is replaced.
bool InProgress(const std::string& folder) {
  auto ends = [&](const std::string& suffix) {
    return folder.size() > suffix.size() && folder.compare(folder.size() - suffix.size(), suffix.size(), suffix) == 0;
  };
  return ends(".partial") || ends(".old");
}

}  // namespace

std::string MapLink(const std::string& folder) { return std::string(kMapsPrefix) + "/" + LinkSegment(folder) + "/"; }

ReportPages::ReportPages(fs::path root, HistoryRows history) : root_(std::move(root)), history_(std::move(history)) {}

HttpPage ReportPages::operator()(const std::string& target) const {
  const std::string prefix = kReportsPrefix;
  if (target.rfind(prefix, 0) != 0) return NotFound();
  const std::string rest = target.substr(prefix.size());  // "", "/", "/?q", "/ID/..."
  const std::string rest_path = rest.substr(0, rest.find_first_of("?#"));
  if (rest_path.empty()) return Redirect(prefix + "/");
  if (rest_path == "/") {
    const size_t q = rest.find('?');
    if (q != std::string::npos) {
      const std::string query = rest.substr(q + 1);
      if (const std::optional<std::string> at = QueryValue(query, "at")) return ReportAt(*at);
    }
    HttpPage page;
    page.content_type = "text/html; charset=utf-8";
    page.body = IndexHtml();
    return page;
  }
  return FileUnder(prefix, root_, rest);
}

// /scans/?at=MS: the report of the scan whose figures the daemon exported at
// Unix time MS (ms, Grafana's ${__value.time}): the newest one published at
// or before it. A scan is published when its diagnostics.json is written
// (the gauges change right after), so that file's time decides; the end of
// the recording would name a scan whose figures were not out yet. One
// daemon exports one robot and side, so no label narrows the choice.
HttpPage ReportPages::ReportAt(const std::string& at_text) const {
  char* end = nullptr;
  const double at_ms = std::strtod(at_text.c_str(), &end);
  if (at_text.empty() || *end != '\0' || !std::isfinite(at_ms)) {
    HttpPage page;
    page.status = 400;
    page.body = "at must be a Unix time in milliseconds\n";
    return page;
  }
  const int64_t at_ns = int64_t(std::clamp(at_ms, -9e12, 9e12) * 1e6);
  const std::vector<Entry> entries = Entries();
  const Entry* best = nullptr;
  for (const Entry& e : entries)
    if (e.published_ns <= at_ns && (!best || e.published_ns > best->published_ns)) best = &e;
  HttpPage page;
  if (!best) {
    page.status = 404;
    page.body = "no scan was published by then\n";
    return page;
  }
  page.status = 302;
  page.location = std::string(kReportsPrefix) + "/" + LinkSegment(best->id) + "/";
  page.body = "see " + page.location + "\n";
  return page;
}

std::vector<ReportPages::Entry> ReportPages::Entries() const {
  std::vector<ScanRecord> rows;
  if (history_) rows = history_();
  std::map<std::string, ScanRecord> by_id;
  for (ScanRecord& r : rows) by_id[r.scan_id] = std::move(r);

  std::vector<Entry> entries;
  std::error_code ec;
  for (fs::directory_iterator it(root_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string id = it->path().filename().string();
    if (id.empty() || id.front() == '.') continue;
    std::error_code fe;
    if (it->is_symlink(fe)) continue;  // the daemon makes none; one may lead out
    if (!it->is_directory(fe) || !fs::is_regular_file(it->path() / "index.html", fe)) continue;
    Entry e;
    e.id = id;
    auto found = by_id.find(id);
    if (found != by_id.end()) {
      e.record = found->second;
      e.time_ns = e.record->end_ns;
    } else {
      e.time_ns = FileTimeNs(it->path() / "index.html");
    }
    e.published_ns = FileTimeNs(it->path() / "diagnostics.json");
    if (e.published_ns == 0) e.published_ns = e.time_ns;
    entries.push_back(std::move(e));
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    return a.time_ns != b.time_ns ? a.time_ns > b.time_ns : a.id > b.id;
  });
  return entries;
}

std::string ReportPages::IndexHtml() const {
  std::vector<Entry> entries = Entries();
  const size_t total = entries.size();
  if (entries.size() > size_t(kReportIndexLimit)) entries.resize(size_t(kReportIndexLimit));

  std::string html = IndexHead("combwatch scan reports", "Scan reports",
                                "td.n{text-align:right;font-variant-numeric:tabular-nums}"
                                ".OK{color:#1a7f37}.WARN{color:#9a6700;font-weight:600}.ERROR{color:#cf222e;font-weight:700}"
                                ".STALE{color:#777}");
  html += "<p id=\"count\" data-total=\"" + std::to_string(total) + "\">" + std::to_string(total) +
          " report(s)" + (total > entries.size() ? ", the newest " + std::to_string(entries.size()) + " listed" : "") +
          ", newest first. Maps: <a href=\"" + std::string(kMapsPrefix) + "/\">" + kMapsPrefix +
          "/</a>. Metrics: <a href=\"/metrics\">/metrics</a>.</p>\n";
  html +=
      "<table id=\"scans\"><thead><tr><th>scan</th><th>robot</th><th>side</th><th>ended (UTC)</th>"
      "<th>frames</th><th>intra-row success</th><th>correction median (px)</th><th>health</th></tr></thead><tbody>\n";
  for (const Entry& e : entries) {
    html += "<tr data-scan=\"" + EscapeHtml(e.id) + "\"><td><a href=\"" + EscapeHtml(LinkSegment(e.id)) + "/\">" +
            EscapeHtml(e.id) + "</a></td>";
    const ScanRecord* r = e.record ? &*e.record : nullptr;
    html += "<td>" + (r ? EscapeHtml(r->robot) : std::string()) + "</td><td>" +
            (r ? EscapeHtml(r->side) : std::string()) + "</td>";
    html += "<td>" + (e.time_ns ? FormatUtc(e.time_ns, "%Y-%m-%d %H:%M:%S") : std::string("?")) + "</td>";
    html += "<td class=\"n\">" + (r ? std::to_string(r->frames) : std::string()) + "</td>";
    html += "<td class=\"n\">" +
            (r && r->has_summary ? Fixed(100.0 * r->summary.success_ratio, 1) + " %" : std::string()) + "</td>";
    html += "<td class=\"n\">" +
            (r && r->has_summary ? Fixed(r->summary.correction_norm.median, 2) : std::string()) + "</td>";
    const std::string health = r ? r->worst_health : "";
    html += "<td class=\"" + EscapeHtml(health) + "\" title=\"" + (r ? EscapeHtml(r->health) : std::string()) +
            "\">" + (health.empty() ? std::string("not recorded") : EscapeHtml(health)) + "</td></tr>\n";
  }
  html += "</tbody></table>\n</body></html>\n";
  return html;
}

MapPages::MapPages(fs::path root) : root_(std::move(root)) {}

HttpPage MapPages::operator()(const std::string& target) const {
  const std::string prefix = kMapsPrefix;
  if (target.rfind(prefix, 0) != 0) return NotFound();
  const std::string rest = target.substr(prefix.size());
  const std::string rest_path = rest.substr(0, rest.find_first_of("?#"));
  if (rest_path.empty()) return Redirect(prefix + "/");
  if (rest_path == "/") {
    HttpPage page;
    page.content_type = "text/html; charset=utf-8";
    page.body = IndexHtml();
    return page;
  }
  const size_t next = rest_path.find('/', 1);
  const std::optional<std::string> folder =
      http::PercentDecode(std::string_view(rest_path).substr(1, next == std::string::npos ? std::string::npos : next - 1));
  if (!folder || InProgress(*folder)) return NotFound();
  return FileUnder(prefix, root_, rest);
}

std::string MapPages::IndexHtml() const {
  struct Entry {
    std::string id;
    int64_t time_ns = 0;
    bool fused = false;
  };
  std::vector<Entry> entries;
  std::error_code ec;
  for (fs::directory_iterator it(root_, ec), end; !ec && it != end; it.increment(ec)) {
    const std::string id = it->path().filename().string();
    if (id.empty() || id.front() == '.' || InProgress(id)) continue;
    std::error_code fe;
    if (it->is_symlink(fe)) continue;  // the daemon makes none; one may lead out
    if (!it->is_directory(fe) || !fs::is_regular_file(it->path() / "index.html", fe)) continue;
    entries.push_back({id, FileTimeNs(it->path() / "index.html"), id.rfind("fused-", 0) == 0});
  }
  std::sort(entries.begin(), entries.end(), [](const Entry& a, const Entry& b) {
    if (a.fused != b.fused) return a.fused;
    return a.time_ns != b.time_ns ? a.time_ns > b.time_ns : a.id > b.id;
  });
  std::string html = IndexHead("combwatch maps", "Maps", "");
  html += "<p id=\"count\" data-total=\"" + std::to_string(entries.size()) + "\">" + std::to_string(entries.size()) +
          " map(s) with a viewer: the fused maps first, then newest first. Reports: <a href=\"" +
          std::string(kReportsPrefix) + "/\">" + kReportsPrefix + "/</a>.</p>\n";
  html += "<table id=\"maps\"><thead><tr><th>map</th><th>kind</th><th>written (UTC)</th></tr></thead><tbody>\n";
  for (const Entry& e : entries) {
    html += "<tr data-map=\"" + EscapeHtml(e.id) + "\"><td><a href=\"" + EscapeHtml(LinkSegment(e.id)) + "/\">" +
            EscapeHtml(e.id) + "</a></td><td>" + (e.fused ? "fused (the last scans of a robot and side)" : "scan") +
            "</td><td>" + (e.time_ns ? FormatUtc(e.time_ns, "%Y-%m-%d %H:%M:%S") : std::string("?")) + "</td></tr>\n";
  }
  html += "</tbody></table>\n</body></html>\n";
  return html;
}

}  // namespace combwatch
