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
ComponentHealth Above(Component c, double value, double warn, double error, const char* what) {
  if (value > error) return {c, ComponentStatus::kError, Format(what, value, error) + " (error)"};
  if (value > warn) return {c, ComponentStatus::kWarn, Format(what, value, warn) + " (warn)"};
  return {c, ComponentStatus::kOk, ""};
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
  ComponentHealth out = a;
  out.reason = a.reason.empty() ? b.reason : a.reason + "; " + b.reason;
  return out;
}

ComponentHealth Driver(Component c, const DriverState& d, int64_t now_ns, const HealthThresholds& t) {
  if (!d.configured) return {c, ComponentStatus::kOk, "not configured"};
  if (d.up && d.fault.empty()) return {c, ComponentStatus::kOk, ""};
  if (d.up) {
    const double s = double(std::max<int64_t>(0, now_ns - d.fault_since_ns)) * 1e-9;
    const auto status = s > t.driver_down_seconds ? ComponentStatus::kError : ComponentStatus::kWarn;
    return {c, status, d.fault + Format(" for %.0f s (error after %.0f s)", s, t.driver_down_seconds)};
  }
  const double down_s = double(std::max<int64_t>(0, now_ns - d.down_since_ns)) * 1e-9;
  const auto status = down_s > t.driver_down_seconds ? ComponentStatus::kError : ComponentStatus::kWarn;
  return {c, status, Format("driver down for %.0f s (error after %.0f s)", down_s, t.driver_down_seconds)};
}

}  // namespace

const char* ComponentStatusName(ComponentStatus status) {
  switch (status) {
    case ComponentStatus::kOk: return "OK";
    case ComponentStatus::kWarn: return "WARN";
    case ComponentStatus::kError: return "ERROR";
    case ComponentStatus::kStale: return "STALE";
  }
  return "ERROR";
}

const char* ComponentName(Component component) {
  switch (component) {
    case Component::kRegistration: return "registration";
    case Component::kOdometry: return "odometry";
    case Component::kMount: return "mount";
    case Component::kCamera: return "camera";
    case Component::kPositions: return "positions";
    case Component::kStorage: return "storage";
    case Component::kMapping: return "mapping";
  }
  return "unknown";
}

bool ParseComponent(const std::string& name, Component* component) {
  for (Component c : kAllComponents) {
    if (name == ComponentName(c)) {
      *component = c;
      return true;
    }
  }
  return false;
}

bool HealthThresholds::IsValid(std::string* error) const {
  auto in01 = [](double v) { return v >= 0 && v <= 1; };
  if (!in01(success_ratio_warn) || !in01(success_ratio_error)) {
    *error = "success_ratio_warn and success_ratio_error must be in [0, 1]";
    return false;
  }
  if (success_ratio_error > success_ratio_warn) {
    *error = "success_ratio_error must not exceed success_ratio_warn (lower is worse)";
    return false;
  }
  struct Pair { const char* name; double warn, error; };
  for (const Pair& p : {Pair{"drift_px_per_step", drift_px_per_step_warn, drift_px_per_step_error},
                        Pair{"correction_median_px", correction_median_px_warn, correction_median_px_error},
                        Pair{"affine_deviation", affine_deviation_warn, affine_deviation_error},
                        Pair{"storage_free_bytes", storage_free_bytes_error, storage_free_bytes_warn}}) {
    if (!(p.warn >= 0) || !(p.error >= 0) || !std::isfinite(p.warn) || !std::isfinite(p.error)) {
      *error = std::string(p.name) + " thresholds must be finite and >= 0";
      return false;
    }
    if (p.warn > p.error) {
      *error = std::string(p.name) + (p.name == std::string("storage_free_bytes")
                                           ? "_error must not exceed its _warn (less free space is worse)"
                                           : "_warn must not exceed its _error");
      return false;
    }
  }
  if (!(max_seconds_without_scan > 0) || !std::isfinite(max_seconds_without_scan)) {
    *error = "max_seconds_without_scan must be > 0";
    return false;
  }
  if (!(driver_down_seconds >= 0) || !std::isfinite(driver_down_seconds)) {
    *error = "driver_down_seconds must be >= 0";
    return false;
  }
  return true;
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
  for (int i = 0; i < kComponentCount; ++i) report.components[i] = {kAllComponents[i], ComponentStatus::kOk, ""};
  auto set = [&](const ComponentHealth& h) { report.components[static_cast<int>(h.component)] = h; };

  // The three components judged from the last scan.
  std::string stale;
  if (!in.last_scan) {
    stale = "no completed scan yet";
  } else {
    const double age_s = double(in.now_ns - in.last_scan_completed_ns) * 1e-9;
    if (age_s > t.max_seconds_without_scan) {
      stale = Format("last scan %.0f s ago (stale after %.0f s)", age_s, t.max_seconds_without_scan);
    } else if (in.last_scan->pairs < t.min_pairs) {
      stale = Format("last scan has %.0f adjacent pairs (< %.0f, no verdict)", double(in.last_scan->pairs),
                     double(t.min_pairs));
    }
  }
  if (!stale.empty()) {
    for (Component c : {Component::kRegistration, Component::kOdometry, Component::kMount}) {
      set({c, ComponentStatus::kStale, stale});
    }
  } else {
    const ScanSummary& s = *in.last_scan;
    // The health figure: pairs a bee carpet did not hide.
    const bool visible = s.visible_pairs > 0;
    const double ratio = visible ? s.success_ratio_visible : s.success_ratio;
    const char* what = visible ? "visible-pair success ratio %.2f < %.2f" : "success ratio %.2f < %.2f";
    if (ratio < t.success_ratio_error) {
      set({Component::kRegistration, ComponentStatus::kError, Format(what, ratio, t.success_ratio_error) + " (error)"});
    } else if (ratio < t.success_ratio_warn) {
      set({Component::kRegistration, ComponentStatus::kWarn, Format(what, ratio, t.success_ratio_warn) + " (warn)"});
    }

    ComponentHealth odo{Component::kOdometry, ComponentStatus::kOk, ""};
    struct Dir { const char* name; const DirectionSummary* d; };
    for (const Dir& dir : {Dir{"forward", &s.forward}, Dir{"reverse", &s.reverse}}) {
      if (dir.d->pairs == 0 || dir.d->success_ratio == 0) continue;  // no successful pair: no drift figure
      for (int axis = 0; axis < 2; ++axis) {
        const std::string label = std::string("drift ") + (axis ? "y " : "x ") + dir.name + " |%.2f| px/step > %.2f";
        odo = Worse(odo, Above(Component::kOdometry, std::abs(dir.d->drift_px_per_step[axis]),
                               t.drift_px_per_step_warn, t.drift_px_per_step_error, label.c_str()));
      }
    }
    if (s.correction_norm.count > 0) {
      odo = Worse(odo, Above(Component::kOdometry, s.correction_norm.median, t.correction_median_px_warn,
                             t.correction_median_px_error, "median correction %.2f px > %.2f"));
    }
    set(odo);
    if (s.affine_deviation.count > 0) {
      set(Above(Component::kMount, s.affine_deviation.median, t.affine_deviation_warn, t.affine_deviation_error,
                "median affine deviation %.4f > %.4f"));
    }
  }

  set(Driver(Component::kCamera, in.camera, in.now_ns, t));
  set(Driver(Component::kPositions, in.positions, in.now_ns, t));

  ComponentHealth storage{Component::kStorage, ComponentStatus::kOk, ""};
  if (in.storage_write_failed) {
    storage = {Component::kStorage, ComponentStatus::kError,
               "write failed" + (in.storage_error.empty() ? std::string() : ": " + in.storage_error)};
  }
  if (in.storage_free_bytes) {
    const double free_gb = *in.storage_free_bytes / 1e9;
    ComponentHealth space{Component::kStorage, ComponentStatus::kOk, ""};
    if (*in.storage_free_bytes < t.storage_free_bytes_error) {
      space = {Component::kStorage, ComponentStatus::kError,
               Format("%.1f GB free < %.1f GB (error)", free_gb, t.storage_free_bytes_error / 1e9)};
    } else if (*in.storage_free_bytes < t.storage_free_bytes_warn) {
      space = {Component::kStorage, ComponentStatus::kWarn,
               Format("%.1f GB free < %.1f GB (warn)", free_gb, t.storage_free_bytes_warn / 1e9)};
    }
    storage = Worse(storage, space);
  } else if (storage.status == ComponentStatus::kOk) {
    storage.reason = "free space unknown";
  }
  set(storage);

  ComponentHealth mapping{Component::kMapping, ComponentStatus::kOk, ""};
  if (in.last_mapping_job_failed) {
    mapping = {Component::kMapping, ComponentStatus::kWarn,
               "last mapping job failed" + (in.mapping_error.empty() ? std::string() : ": " + in.mapping_error)};
  }
  if (in.mapping_queue_depth > t.mapping_queue_warn) {
    mapping = Worse(mapping, {Component::kMapping, ComponentStatus::kWarn,
                              Format("%.0f jobs queued > %.0f", double(in.mapping_queue_depth),
                                     double(t.mapping_queue_warn))});
  }
  set(mapping);
  return report;
}

}  // namespace combwatch
