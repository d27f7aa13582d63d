// combwatch history: the per-scan trend table from the daemon's SQLite history.
// Opens the database read-only (never creates, migrates or re-queues), so it
// is safe to run while combwatchd writes to it.
#include <cstdio>
#include <ctime>

#include "core/clock.h"
#include "daemon/cli/cli_common.h"
#include "diagnostics/history/history.h"

namespace combwatch::cli {
namespace {

// The daemon's StateDirectory=combwatch.
constexpr const char* kDefaultDb = "/var/lib/combwatch/history.db";

struct HistoryArgs {
  std::string db = kDefaultDb;
  int last = 20;
  std::string robot, side;
  bool json = false;
};

void Bind(CLI::App& c, HistoryArgs& a) {
  c.add_option("--db", a.db, "History database (combwatchd's STATE_DIR/history.db)")->capture_default_str();
  c.add_option("--last", a.last, "Newest N scans (0 = all)")->capture_default_str()->check(CLI::NonNegativeNumber);
  c.add_option("--robot", a.robot, "Only this robot");
  c.add_option("--side", a.side, "Only this side");
  c.add_flag("--json", a.json, "One JSON array instead of the table");
}

std::string Date(int64_t ns) { return FormatUtc(ns, "%Y-%m-%d %H:%M"); }

nlohmann::json RowJson(const ScanRecord& r, const std::string& mapping) {
  nlohmann::json j = {{"scan_id", r.scan_id},       {"robot", r.robot},     {"side", r.side},
                      {"start_ns", r.start_ns},     {"end_ns", r.end_ns},   {"outcome", ScanOutcomeName(r.outcome)},
                      {"frames", r.frames},         {"health", r.health},   {"worst_health", r.worst_health},
                      {"mapping", mapping},         {"spool_dir", r.spool_dir}};
  if (r.has_summary) {
    const ScanSummary& s = r.summary;
    j["success_ratio"] = s.success_ratio;
    j["success_ratio_visible"] = s.success_ratio_visible;
    j["correction_median_px"] = {s.correction_x.median, s.correction_y.median};
    j["drift_px_per_step"] = {{"forward", {s.forward.drift_px_per_step[0], s.forward.drift_px_per_step[1]}},
                              {"reverse", {s.reverse.drift_px_per_step[0], s.reverse.drift_px_per_step[1]}}};
    // null where no pair measured the figure (no affine pair: a bee carpet)
    j["affine_deviation_median"] =
        s.affine_deviation.count > 0 ? nlohmann::json(s.affine_deviation.median) : nlohmann::json(nullptr);
  }
  return j;
}

int Run(const HistoryArgs& a) {
  HistoryOptions o;
  o.read_only = true;
  auto db = HistoryDb::Open(a.db, o);
  if (!db.ok()) return Fail(db.error().message);
  auto scans = (*db)->Scans({a.last, a.robot, a.side});
  if (!scans.ok()) return Fail(scans.error().message);
  auto jobs = (*db)->Jobs();
  if (!jobs.ok()) return Fail(jobs.error().message);
  std::map<std::string, std::string> mapping;
  std::map<std::string, const MappingJob*> job_of;
  for (const MappingJob& j : *jobs) {
    mapping[j.scan_id] = JobStateName(j.state);
    job_of[j.scan_id] = &j;
  }
  auto mapping_of = [&](const std::string& id) {
    auto it = mapping.find(id);
    return it == mapping.end() ? std::string("-") : it->second;
  };

  if (a.json) {
    nlohmann::json out = nlohmann::json::array();
    for (const ScanRecord& r : *scans) {
      nlohmann::json row = RowJson(r, mapping_of(r.scan_id));
      // The job's backend details: the Slurm job ids and the last polled state.
      if (auto it = job_of.find(r.scan_id); it != job_of.end()) {
        const MappingJob& j = *it->second;
        row["mapping_job"] = {{"backend", j.backend},           {"attempts", j.attempts},
                              {"external_id", j.external_id},   {"external_state", j.external_state},
                              {"submit_failures", j.submit_failures}, {"error", j.error},
                              {"output_dir", j.output_dir}};
      }
      out.push_back(row);
    }
    std::printf("%s\n", out.dump(2).c_str());
    return 0;
  }
  if (scans->empty()) {
    std::printf("no scans in %s\n", a.db.c_str());
    return 0;
  }
  std::printf("%-16s  %-24s %6s %7s %7s %13s %15s %15s %8s %-7s %-8s\n", "date (UTC)", "scan", "frames", "success",
              "visible", "corr x/y px", "drift fwd px", "drift rev px", "affine", "health", "mapping");
  for (const ScanRecord& r : *scans) {
    const std::string id = r.scan_id.size() > 24 ? r.scan_id.substr(0, 23) + "~" : r.scan_id;
    if (!r.has_summary) {
      std::printf("%-16s  %-24s %6lld %7s %7s %13s %15s %15s %8s %-7s %-8s\n", Date(r.end_ns).c_str(), id.c_str(),
                  (long long)r.frames, "-", "-", "-", "-", "-", "-",
                  r.worst_health.empty() ? ScanOutcomeName(r.outcome) : r.worst_health.c_str(),
                  mapping_of(r.scan_id).c_str());
      continue;
    }
    const ScanSummary& s = r.summary;
    char corr[32], fwd[32], rev[32], aff[32] = "-";
    std::snprintf(corr, sizeof corr, "%.2f/%.2f", s.correction_x.median, s.correction_y.median);
    std::snprintf(fwd, sizeof fwd, "%+.2f/%+.2f", s.forward.drift_px_per_step[0], s.forward.drift_px_per_step[1]);
    std::snprintf(rev, sizeof rev, "%+.2f/%+.2f", s.reverse.drift_px_per_step[0], s.reverse.drift_px_per_step[1]);
    if (s.affine_deviation.count > 0) std::snprintf(aff, sizeof aff, "%.4f", s.affine_deviation.median);
    std::printf("%-16s  %-24s %6lld %6.1f%% %6.1f%% %13s %15s %15s %8s %-7s %-8s\n", Date(r.end_ns).c_str(),
                id.c_str(), (long long)r.frames, 100 * s.success_ratio, 100 * s.success_ratio_visible, corr, fwd, rev,
                aff, r.worst_health.empty() ? "-" : r.worst_health.c_str(),
                mapping_of(r.scan_id).c_str());
  }
  return 0;
}

}  // namespace

void AddHistoryCommand(CLI::App& app, Subcommands& out) {
  Register<HistoryArgs>(app, out, "history", "Print the per-scan trend table from combwatchd's history database",
                        Bind, Run);
}

}  // namespace combwatch::cli
