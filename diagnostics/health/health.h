// Health rules: the per-component verdict the daemon exports
// (combwatch_component_status), drives the GPIO fault line with (any ERROR)
// and writes to the history. Pure functions of their inputs: no clock, no I/O;
// the caller passes `now_ns` and what it knows about the drivers.
//
// Components and what decides them:
//   registration  intra-row success ratio of the last scan (the health figure:
//                 success_ratio_visible, pairs with occlusion <= the diagnosis'
//                 visible_occlusion; success_ratio when no pair was visible).
//                 A drop means blur, focus loss, vibration or dirt / propolis
//                 on the glass.
//   odometry      |drift| (signed mean correction, px per step, per axis and
//                 direction) and the median correction norm of the last scan.
//   mount         median affine deviation of the last scan (a loose mount or
//                 a tilted camera).
//   camera        the frame source is up, or has been down for less than
//                 driver_down_seconds.
//   positions     the CAN position source, the same way; also a source that
//                 is open but not delivering (a CAN bus-off, no report for
//                 10 report periods during a scan): WARN, ERROR once that has
//                 lasted driver_down_seconds.
//   storage       the spool's free space, and whether the last spool write failed.
//   mapping       the last mapping job failed, or the queue is too deep.
// The three scan components are STALE when there has been no completed scan
// yet, or none for more than max_seconds_without_scan; too few pairs in the
// last scan (min_pairs) also makes them STALE, since no verdict can be drawn.
// A threshold of a WARN level must not exceed its ERROR level.
#pragma once

#include <array>
#include <cstdint>
#include <optional>
#include <string>

#include "diagnostics/diagnose.h"

namespace combwatch {

enum class ComponentStatus { kOk = 0, kWarn = 1, kError = 2, kStale = 3 };  // the exported gauge values
const char* ComponentStatusName(ComponentStatus status);  // "OK", "WARN", "ERROR", "STALE"

enum class Component { kRegistration, kOdometry, kMount, kCamera, kPositions, kStorage, kMapping };
inline constexpr int kComponentCount = 7;
inline constexpr std::array<Component, kComponentCount> kAllComponents = {
    Component::kRegistration, Component::kOdometry, Component::kMount,   Component::kCamera,
    Component::kPositions,    Component::kStorage,  Component::kMapping};
const char* ComponentName(Component component);  // "registration", ..., the metric label value
bool ParseComponent(const std::string& name, Component* component);

struct HealthThresholds {
  double success_ratio_warn = 0.8;    // below: WARN
  double success_ratio_error = 0.5;   // below: ERROR
  double drift_px_per_step_warn = 2.0;   // |signed mean correction| on either axis / direction, above: WARN
  double drift_px_per_step_error = 5.0;
  double correction_median_px_warn = 3.0;  // median |correction|, above: WARN
  double correction_median_px_error = 8.0;
  double affine_deviation_warn = 0.01;     // median affine deviation, above: WARN
  double affine_deviation_error = 0.03;
  double max_seconds_without_scan = 6 * 3600.0;  // longer: the scan components go STALE
  double driver_down_seconds = 30;                // a driver down longer: ERROR (shorter: WARN)
  size_t min_pairs = 10;                          // fewer adjacent pairs: no verdict (STALE)
  double storage_free_bytes_warn = 20e9;
  double storage_free_bytes_error = 5e9;
  size_t mapping_queue_warn = 5;                  // pending jobs, above: WARN

  bool IsValid(std::string* error) const;
};

// What a driver looked like at evaluation time.
struct DriverState {
  bool configured = true;     // false: the component is not used here (reported OK, "not configured")
  bool up = false;
  int64_t down_since_ns = 0;  // when it went down (or the daemon started), if !up
  std::string fault;          // up but not delivering: why ("CAN bus-off"); empty = none
  int64_t fault_since_ns = 0;
};

struct HealthInputs {
  int64_t now_ns = 0;
  std::optional<ScanSummary> last_scan;  // the last completed scan's summary, if any
  int64_t last_scan_completed_ns = 0;
  DriverState camera, positions;
  std::optional<double> storage_free_bytes;  // nullopt: unknown (OK, "free space unknown")
  bool storage_write_failed = false;         // the last spool / history write failed
  std::string storage_error;                 // its message
  bool last_mapping_job_failed = false;
  std::string mapping_error;
  size_t mapping_queue_depth = 0;
};

struct ComponentHealth {
  Component component = Component::kRegistration;
  ComponentStatus status = ComponentStatus::kOk;
  std::string reason;  // one human line: "success ratio 0.42 < 0.50 (error)"
};

struct HealthReport {
  std::array<ComponentHealth, kComponentCount> components;  // in kAllComponents order
  const ComponentHealth& Of(Component c) const { return components[static_cast<int>(c)]; }
  bool AnyError() const;              // drives the GPIO fault line
  ComponentStatus Worst() const;      // ERROR > WARN > STALE > OK
  std::string Summary() const;        // "registration=OK odometry=WARN(...) ..." one line
};

HealthReport EvaluateHealth(const HealthInputs& inputs, const HealthThresholds& thresholds);

}  // namespace combwatch
