#include "diagnostics/health/health.h"

#include <algorithm>
#include <cmath>
#include <cstdio>

namespace combwatch {
namespace {

std::string Format(const char* fmt, double a, double b) {
  char buf[160];
  std::snprintf(buf, sizeof buf, fmt, a, b);
  return buf;
}

// Higher is worse against a warn / error pair.
RuleVerdict Above(HealthRule r, double value, double warn, double error, const char* what) {
  if (!std::isfinite(value)) return {r, ComponentStatus::kOk, NAN, "no finite figure"};
  if (value > error) return {r, ComponentStatus::kError, value, Format(what, value, error) + " (error)"};
  if (value > warn) return {r, ComponentStatus::kWarn, value, Format(what, value, warn) + " (warn)"};
  return {r, ComponentStatus::kOk, value, ""};
}

// Lower is worse.
RuleVerdict Below(HealthRule r, double value, double warn, double error, const char* what) {
  if (!std::isfinite(value)) return {r, ComponentStatus::kOk, NAN, "no finite figure"};
  if (value < error) return {r, ComponentStatus::kError, value, Format(what, value, error) + " (error)"};
  if (value < warn) return {r, ComponentStatus::kWarn, value, Format(what, value, warn) + " (warn)"};
  return {r, ComponentStatus::kOk, value, ""};
}

int Severity(ComponentStatus s) {
  switch (s) {
    case ComponentStatus::kOk: return 0;
    case ComponentStatus::kStale: return 1;
    case ComponentStatus::kWarn: return 2;
    case ComponentStatus::kError: return 3;
  }
  return 3;
}

// The worse of two verdicts; the reasons of equal ones are joined.
ComponentHealth Worse(const ComponentHealth& a, const ComponentHealth& b) {
  if (Severity(b.status) > Severity(a.status)) return b;
  if (Severity(b.status) < Severity(a.status) || b.reason.empty()) return a;
  if (a.reason.find(b.reason) != std::string::npos) return a;  // the scan rules' shared STALE reason, once
  ComponentHealth out = a;
  out.reason = a.reason.empty() ? b.reason : a.reason + "; " + b.reason;
  return out;
}

RuleVerdict Driver(HealthRule r, const DriverState& d, int64_t now_ns, const HealthThresholds& t) {
  if (!d.configured) return {r, ComponentStatus::kOk, 0, "not configured"};
  if (d.up && d.fault.empty()) return {r, ComponentStatus::kOk, 0, ""};
  const int64_t since = d.up ? d.fault_since_ns : d.down_since_ns;
  const double s = double(std::max<int64_t>(0, now_ns - since)) * 1e-9;
  const auto status = s > t.driver_down_seconds ? ComponentStatus::kError : ComponentStatus::kWarn;
  const std::string what = d.up ? d.fault : std::string("driver down");
  return {r, status, s, what + Format(" for %.0f s (error after %.0f s)", s, t.driver_down_seconds)};
}

// The scan's drift figure: the largest |drift| over the axes of the
// directions that have a successful pair, and which one it is.
std::optional<std::pair<double, std::string>> WorstDrift(const ScanSummary& s) {
  std::optional<std::pair<double, std::string>> worst;
  struct Dir { const char* name; const DirectionSummary* d; };
  for (const Dir& dir : {Dir{"forward", &s.forward}, Dir{"reverse", &s.reverse}}) {
    if (dir.d->pairs == 0 || dir.d->success_ratio == 0) continue;  // no successful pair: no drift figure
    for (int axis = 0; axis < 2; ++axis) {
      const double v = std::abs(dir.d->drift_px_per_step[axis]);
      if (!std::isfinite(v)) continue;
      if (!worst || v > worst->first) worst = {{v, std::string(axis ? "y " : "x ") + dir.name}};
    }
  }
  return worst;
}

}  // namespace

Component RuleComponent(HealthRule rule) {
  switch (rule) {
    case HealthRule::kRegistrationSuccess:
    case HealthRule::kRegistrationDrop: return Component::kRegistration;
    case HealthRule::kOdometryDrift:
    case HealthRule::kOdometryCorrection: return Component::kOdometry;
    case HealthRule::kMountAffine: return Component::kMount;
    case HealthRule::kScanAge:
    case HealthRule::kFirstScan:
    case HealthRule::kScanPairs: return Component::kScanning;
    case HealthRule::kCamera: return Component::kCamera;
    case HealthRule::kPositions: return Component::kPositions;
    case HealthRule::kStorageFree:
    case HealthRule::kStorageWrite: return Component::kStorage;
    case HealthRule::kMappingJob:
    case HealthRule::kMappingQueue: return Component::kMapping;
  }
  return Component::kMapping;
}

std::vector<RuleLevel> RuleLevels(const HealthThresholds& t) {
  using R = HealthRule;
  const ComponentStatus W = ComponentStatus::kWarn, E = ComponentStatus::kError;
  return {
      {R::kRegistrationSuccess, W, t.success_ratio_warn, "success_ratio_warn"},
      {R::kRegistrationSuccess, E, t.success_ratio_error, "success_ratio_error"},
      {R::kRegistrationDrop, W, t.success_drop_warn, "success_drop_warn"},
      {R::kOdometryDrift, W, t.drift_px_per_step_warn, "drift_px_per_step_warn"},
      {R::kOdometryDrift, E, t.drift_px_per_step_error, "drift_px_per_step_error"},
      {R::kOdometryCorrection, W, t.correction_px_warn, "correction_px_warn"},
      {R::kOdometryCorrection, E, t.correction_px_error, "correction_px_error"},
      {R::kMountAffine, W, t.affine_deviation_warn, "affine_deviation_warn"},
      {R::kMountAffine, E, t.affine_deviation_error, "affine_deviation_error"},
      {R::kScanAge, W, t.seconds_without_scan_warn, "seconds_without_scan_warn"},
      {R::kScanAge, E, t.seconds_without_scan_error, "seconds_without_scan_error"},
      {R::kFirstScan, W, t.seconds_without_scan_warn, "seconds_without_scan_warn"},
      {R::kFirstScan, E, t.seconds_without_scan_error, "seconds_without_scan_error"},
      {R::kScanPairs, W, double(t.min_pairs), "min_pairs"},
      {R::kCamera, E, t.driver_down_seconds, "driver_down_seconds"},
      {R::kPositions, E, t.driver_down_seconds, "driver_down_seconds"},
      {R::kStorageFree, W, t.storage_free_gb_warn, "storage_free_gb_warn"},
      {R::kStorageFree, E, t.storage_free_gb_error, "storage_free_gb_error"},
      {R::kMappingQueue, W, double(t.mapping_queue_warn), "mapping_queue_warn"},
  };
}

std::vector<std::pair<std::string, std::string>> HealthThresholds::Problems(const std::string& prefix) const {
  std::vector<std::pair<std::string, std::string>> out;
  auto key = [&](const char* field) { return prefix + field; };
  auto show = [](double v) {
    char buf[64];
    std::snprintf(buf, sizeof buf, "%.10g", v);
    return std::string(buf);
  };
  auto got = [&](double v) { return " (got " + show(v) + ")"; };
  auto ratio = [&](const char* field, double v) {
    if (!(std::isfinite(v) && v >= 0 && v <= 1)) out.emplace_back(field, "must be in [0, 1]" + got(v));
  };
  auto nonneg = [&](const char* field, double v) {
    if (!(std::isfinite(v) && v >= 0)) out.emplace_back(field, "must be >= 0" + got(v));
  };
  ratio("success_ratio_warn", success_ratio_warn);
  ratio("success_ratio_error", success_ratio_error);
  if (success_ratio_error > success_ratio_warn) {
    out.emplace_back("success_ratio_error", "must be <= " + key("success_ratio_warn") + " (" + show(success_ratio_warn) +
                                                "): a ratio is worse when lower" + got(success_ratio_error));
  }
  ratio("success_drop_warn", success_drop_warn);
  if (!(std::isfinite(success_drop_window_hours) && success_drop_window_hours > 0 &&
        success_drop_window_hours <= 8760)) {
    out.emplace_back("success_drop_window_hours", "must be > 0 and <= 8760 (a year)" + got(success_drop_window_hours));
  }
  struct Pair { const char* warn_field; double warn; const char* error_field; double error; };
  for (const Pair& p : {Pair{"drift_px_per_step_warn", drift_px_per_step_warn, "drift_px_per_step_error",
                             drift_px_per_step_error},
                        Pair{"correction_px_warn", correction_px_warn, "correction_px_error", correction_px_error},
                        Pair{"affine_deviation_warn", affine_deviation_warn, "affine_deviation_error",
                             affine_deviation_error},
                        Pair{"seconds_without_scan_warn", seconds_without_scan_warn, "seconds_without_scan_error",
                             seconds_without_scan_error}}) {
    nonneg(p.warn_field, p.warn);
    nonneg(p.error_field, p.error);
    if (p.error < p.warn) {
      out.emplace_back(p.error_field, "must be >= " + key(p.warn_field) + " (" + show(p.warn) + ")" +
                                          got(p.error));
    }
  }
  if (seconds_without_scan_warn == 0) out.emplace_back("seconds_without_scan_warn", "must be > 0" + got(0));
  nonneg("driver_down_seconds", driver_down_seconds);
  if (min_pairs < 1) out.emplace_back("min_pairs", "must be >= 1" + got(min_pairs));
  nonneg("storage_free_gb_warn", storage_free_gb_warn);
  nonneg("storage_free_gb_error", storage_free_gb_error);
  if (storage_free_gb_error > storage_free_gb_warn) {
    out.emplace_back("storage_free_gb_error", "must be <= " + key("storage_free_gb_warn") + " (" + show(storage_free_gb_warn) +
                                                  "): free space is worse when lower" + got(storage_free_gb_error));
  }
  if (mapping_queue_warn < 0) out.emplace_back("mapping_queue_warn", "must be >= 0" + got(mapping_queue_warn));
  return out;
}

bool HealthThresholds::IsValid(std::string* error) const {
  const auto problems = Problems();
  if (problems.empty()) return true;
  *error = problems.front().first + ": " + problems.front().second;
  return false;
}

bool HealthReport::AnyError() const {
  return std::any_of(components.begin(), components.end(),
                     [](const ComponentHealth& c) { return c.status == ComponentStatus::kError; });
}

ComponentStatus HealthReport::Worst() const {
  ComponentStatus worst = ComponentStatus::kOk;
  for (const ComponentHealth& c : components) {
    if (Severity(c.status) > Severity(worst)) worst = c.status;
  }
  return worst;
}

std::string HealthReport::Summary() const {
  std::string out;
  for (const ComponentHealth& c : components) {
    if (!out.empty()) out += ' ';
    out += std::string(ComponentName(c.component)) + "=" + ComponentStatusName(c.status);
    if (c.status != ComponentStatus::kOk && !c.reason.empty()) out += "(" + c.reason + ")";
  }
  return out;
}

HealthReport EvaluateHealth(const HealthInputs& in, const HealthThresholds& t) {
  HealthReport report;
  for (int i = 0; i < kHealthRuleCount; ++i) report.rules[i] = {kAllHealthRules[i], ComponentStatus::kOk, NAN, ""};
  auto set = [&](const RuleVerdict& v) { report.rules[static_cast<int>(v.rule)] = v; };
  const double warn_s = t.seconds_without_scan_warn, error_s = t.seconds_without_scan_error;

  // Scanning: how long since the last completed scan (or, before the first,
  // since the daemon started).
  // A scan that ended "after now" (the clock was set back) has just ended.
  const double age_s =
      in.last_scan ? double(std::max<int64_t>(0, in.now_ns - in.last_scan_completed_ns)) * 1e-9 : 0.0;
  if (in.last_scan) {
    set(Above(HealthRule::kScanAge, age_s, warn_s, error_s, "last scan %.0f s ago > %.0f s"));
    set({HealthRule::kFirstScan, ComponentStatus::kOk, 0, ""});
    const double pairs = double(in.last_scan->pairs);
    RuleVerdict v{HealthRule::kScanPairs, ComponentStatus::kOk, pairs, ""};
    if (pairs < double(t.min_pairs)) {
      v.status = ComponentStatus::kWarn;
      v.reason = Format("last scan has %.0f adjacent pairs < %.0f: no verdict (positions not decoded? scan cut short?)",
                        pairs, double(t.min_pairs));
    }
    set(v);
  } else {
    const double up_s = in.started_ns > 0 ? double(std::max<int64_t>(0, in.now_ns - in.started_ns)) * 1e-9 : 0;
    RuleVerdict v = Above(HealthRule::kFirstScan, up_s, warn_s, error_s, "no completed scan in %.0f s > %.0f s");
    if (v.status == ComponentStatus::kOk) v.reason = "no completed scan yet";
    set(v);
    set({HealthRule::kScanAge, ComponentStatus::kOk, NAN, "no completed scan yet"});
    set({HealthRule::kScanPairs, ComponentStatus::kOk, NAN, "no completed scan yet"});
  }

  // The rules judged from the last scan.
  std::string stale;
  if (!in.last_scan) {
    stale = "no completed scan yet";
  } else {
    if (age_s > warn_s) {
      stale = Format("last scan %.0f s ago (stale after %.0f s)", age_s, warn_s);
    } else if (in.last_scan->pairs < size_t(std::max(0, t.min_pairs))) {
      stale = Format("last scan has %.0f adjacent pairs (< %.0f, no verdict)", double(in.last_scan->pairs),
                     double(t.min_pairs));
    }
  }
  if (!stale.empty()) {
    for (HealthRule r : {HealthRule::kRegistrationSuccess, HealthRule::kRegistrationDrop, HealthRule::kOdometryDrift,
                         HealthRule::kOdometryCorrection, HealthRule::kMountAffine}) {
      set({r, ComponentStatus::kStale, NAN, stale});
    }
  } else {
    const ScanSummary& s = *in.last_scan;
    // The health figure: pairs a bee carpet did not hide.
    const bool visible = s.visible_pairs > 0;
    const double ratio = visible ? s.success_ratio_visible : s.success_ratio;
    set(Below(HealthRule::kRegistrationSuccess, ratio, t.success_ratio_warn, t.success_ratio_error,
              visible ? "visible-pair success ratio %.2f < %.2f" : "success ratio %.2f < %.2f"));
    if (in.recent_best_success_ratio) {
      // WARN only: a drop has no error level.
      set(Above(HealthRule::kRegistrationDrop, *in.recent_best_success_ratio - ratio, t.success_drop_warn, INFINITY,
                "success ratio %.2f below this side's recent best, more than %.2f"));
    } else {
      set({HealthRule::kRegistrationDrop, ComponentStatus::kOk, NAN, "no earlier scan to compare with"});
    }

    if (const auto worst = WorstDrift(s)) {
      const std::string what = "drift " + worst->second + " |%.2f| px/step > %.2f";
      set(Above(HealthRule::kOdometryDrift, worst->first, t.drift_px_per_step_warn, t.drift_px_per_step_error,
                what.c_str()));
    } else {
      set({HealthRule::kOdometryDrift, ComponentStatus::kOk, NAN, "no successful pair: no drift figure"});
    }
    if (s.correction_norm.count > 0) {
      set(Above(HealthRule::kOdometryCorrection, s.correction_norm.median, t.correction_px_warn,
                t.correction_px_error, "median correction %.2f px > %.2f"));
    } else {
      set({HealthRule::kOdometryCorrection, ComponentStatus::kOk, NAN, "no successful pair: no correction figure"});
    }
    if (s.affine_deviation.count > 0) {
      set(Above(HealthRule::kMountAffine, s.affine_deviation.median, t.affine_deviation_warn,
                t.affine_deviation_error, "median affine deviation %.4f > %.4f"));
    } else {
      set({HealthRule::kMountAffine, ComponentStatus::kOk, NAN, "no successful pair measured the affine part: no affine figure"});
    }
  }

  set(Driver(HealthRule::kCamera, in.camera, in.now_ns, t));
  set(Driver(HealthRule::kPositions, in.positions, in.now_ns, t));

  if (in.storage_write_failed) {
    set({HealthRule::kStorageWrite, ComponentStatus::kError, 1,
         "write failed" + (in.storage_error.empty() ? std::string() : ": " + in.storage_error)});
  } else {
    set({HealthRule::kStorageWrite, ComponentStatus::kOk, 0, ""});
  }
  if (in.storage_free_bytes) {
    set(Below(HealthRule::kStorageFree, *in.storage_free_bytes / 1e9, t.storage_free_gb_warn, t.storage_free_gb_error,
              "%.1f GB free < %.1f GB"));
  } else {
    set({HealthRule::kStorageFree, ComponentStatus::kOk, NAN, "free space unknown"});
  }

  if (in.last_mapping_job_failed) {
    set({HealthRule::kMappingJob, ComponentStatus::kWarn, 1,
         "last mapping job failed" + (in.mapping_error.empty() ? std::string() : ": " + in.mapping_error)});
  } else {
    set({HealthRule::kMappingJob, ComponentStatus::kOk, 0, ""});
  }
  const double depth = double(in.mapping_queue_depth);
  RuleVerdict queue{HealthRule::kMappingQueue, ComponentStatus::kOk, depth, ""};
  if (depth > double(t.mapping_queue_warn)) {
    queue.status = ComponentStatus::kWarn;
    queue.reason = Format("%.0f jobs queued > %.0f", depth, double(t.mapping_queue_warn));
  }
  set(queue);

  // Each component: the worst of its rules (reasons of equally bad ones joined).
  for (int i = 0; i < kComponentCount; ++i) report.components[i] = {kAllComponents[i], ComponentStatus::kOk, ""};
  for (const RuleVerdict& v : report.rules) {
    const Component c = RuleComponent(v.rule);
    ComponentHealth& h = report.components[static_cast<int>(c)];
    // An OK rule's note ("not configured", "free space unknown") only shows while the whole component is OK.
    h = Worse(h, {c, v.status, v.reason});
  }
  return report;
}

}  // namespace combwatch
