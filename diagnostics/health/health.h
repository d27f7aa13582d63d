// Health rules: the per-rule and per-component verdicts the daemon exports
// (combwatch_health_rule_status, combwatch_component_status), drives the GPIO
// fault line with (any ERROR) and writes to the history. Pure functions of
// their inputs: no clock, no I/O; the caller passes `now_ns` and what it knows
// about the drivers.
//
// Every verdict comes from one rule; a component is the worst of its rules.
//   rule                  component     value (combwatch_health_rule_value)        WARN / ERROR when
//   registration_success  registration  intra-row success ratio of the last scan  below success_ratio_warn / _error
//                                       (success_ratio_visible: pairs with occlusion <= the diagnosis'
//                                       visible_occlusion; success_ratio when no pair was visible).
//                                       A drop means blur, focus loss, vibration or dirt on the glass.
//   registration_drop     registration  best ratio of this robot and side over     above success_drop_warn / never
//                                       success_drop_window_hours minus this one
//   odometry_drift        odometry      max |drift| (signed mean correction, px    above drift_px_per_step_warn / _error
//                                       per step) over axes and directions
//   odometry_correction   odometry      median correction norm, px                 above correction_px_warn / _error
//   mount_affine          mount         median affine deviation (loose mount,      above affine_deviation_warn / _error
//                                       tilted camera)
//   scan_age              scanning      seconds since the last completed scan      above seconds_without_scan_warn / _error
//   first_scan            scanning      seconds since the daemon started, while    the same levels
//                                       no scan has completed yet (0 after one)
//   scan_pairs            scanning      adjacent pairs of the last scan            below min_pairs / never
//                                       (a scan that completes with too few pairs
//                                       to judge: positions not decoded, a scan
//                                       cut short; the scan rules are STALE)
//   camera, positions     camera, ...   seconds the driver has been down or not    WARN at once / ERROR after
//                                       delivering (CAN bus-off, silence)           driver_down_seconds
//   storage_free          storage       free GB of the state directory             below storage_free_gb_warn / _error
//   storage_write         storage       1 when the last spool / history write      never / at once
//                                       failed
//   mapping_job           mapping       1 when the last mapping job failed         at once / never
//   mapping_queue         mapping       pending mapping jobs                       above mapping_queue_warn / never
// The scan rules (registration_*, odometry_*, mount_affine) are STALE when
// there has been no completed scan yet, or none for more than
// seconds_without_scan_warn, or the last scan had fewer than min_pairs
// adjacent pairs: no verdict can be drawn, and the scanning rules say why.
// A rule with no figure (no successful pair in a direction, no free-space
// reading, a figure that is not finite) is OK with a reason. A scan that ended
// "after now" (the clock set back) counts as just ended.
// The thresholds are the daemon's [health] section (daemon/config), one type
// from the config file to the alert rules: combwatch_health_threshold carries
// each of them, and the alert rules key on the daemon's verdicts.
#pragma once

#include <array>
#include <cstdint>
#include <limits>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "diagnostics/diagnose.h"
#include "core/enum_names.h"

namespace combwatch {

enum class ComponentStatus { kOk = 0, kWarn = 1, kError = 2, kStale = 3 };  // the exported gauge values
inline constexpr EnumName<ComponentStatus> kComponentStatusNames[] = {
    {ComponentStatus::kOk, "OK"}, {ComponentStatus::kWarn, "WARN"}, {ComponentStatus::kError, "ERROR"},
    {ComponentStatus::kStale, "STALE"}};
constexpr std::span<const EnumName<ComponentStatus>> EnumNames(ComponentStatus) { return kComponentStatusNames; }
inline const char* ComponentStatusName(ComponentStatus v) { return NameOf(v); }

enum class Component { kRegistration, kOdometry, kMount, kScanning, kCamera, kPositions, kStorage, kMapping };
inline constexpr int kComponentCount = 8;
inline constexpr std::array<Component, kComponentCount> kAllComponents = {
    Component::kRegistration, Component::kOdometry, Component::kMount,   Component::kScanning,
    Component::kCamera,       Component::kPositions, Component::kStorage, Component::kMapping};
inline constexpr EnumName<Component> kComponentNames[] = {
    {Component::kRegistration, "registration"}, {Component::kOdometry, "odometry"}, {Component::kMount, "mount"},
    {Component::kScanning, "scanning"}, {Component::kCamera, "camera"}, {Component::kPositions, "positions"},
    {Component::kStorage, "storage"}, {Component::kMapping, "mapping"}};
constexpr std::span<const EnumName<Component>> EnumNames(Component) { return kComponentNames; }
static_assert(std::size(kComponentNames) == kComponentCount);
inline const char* ComponentName(Component v) { return NameOf(v); }
inline bool ParseComponent(const std::string& name, Component* out) { return ParseEnum(name, out); }

// The levels of every rule. Ratios and free space are bad when *below* their
// level, everything else when *above*; an error level is at least as far out
// as its warning level. These defaults are the shipped ones (the example
// config systemd/combwatchd.toml carries the same values; a test checks).
struct HealthThresholds {
  double success_ratio_warn = 0.80;      // registration_success
  double success_ratio_error = 0.50;
  double success_drop_warn = 0.15;       // registration_drop: below the recent best by more than this
  double success_drop_window_hours = 72;  // at most 8760 (a year)
  double drift_px_per_step_warn = 0.5;   // odometry_drift
  double drift_px_per_step_error = 1.5;
  double correction_px_warn = 2.0;       // odometry_correction
  double correction_px_error = 5.0;
  double affine_deviation_warn = 0.01;   // mount_affine
  double affine_deviation_error = 0.03;
  double seconds_without_scan_warn = 6 * 3600.0;   // scan_age, first_scan; also when the scan rules go STALE
  double seconds_without_scan_error = 24 * 3600.0;
  double driver_down_seconds = 30;       // camera, positions: down or not delivering longer: ERROR
  int min_pairs = 10;                    // fewer adjacent pairs in the last scan: scan rules STALE, scan_pairs WARN
  double storage_free_gb_warn = 20;      // storage_free
  double storage_free_gb_error = 5;
  int mapping_queue_warn = 5;            // mapping_queue: pending jobs above this: WARN

  // Every problem as (field name, message), e.g. ("drift_px_per_step_error",
  // "must be >= drift_px_per_step_warn (0.5) (got 0.2)"); empty = valid. A
  // field named in a message gets `prefix` ("health.": the config key). A
  // value that is not finite fails every range.
  std::vector<std::pair<std::string, std::string>> Problems(const std::string& prefix = "") const;
  bool IsValid(std::string* error) const;  // the first problem as "field: message"
};

enum class HealthRule {
  kRegistrationSuccess, kRegistrationDrop, kOdometryDrift, kOdometryCorrection, kMountAffine,
  kScanAge, kFirstScan, kScanPairs, kCamera, kPositions, kStorageFree, kStorageWrite, kMappingJob, kMappingQueue
};
inline constexpr int kHealthRuleCount = 14;
inline constexpr std::array<HealthRule, kHealthRuleCount> kAllHealthRules = {
    HealthRule::kRegistrationSuccess, HealthRule::kRegistrationDrop, HealthRule::kOdometryDrift,
    HealthRule::kOdometryCorrection,  HealthRule::kMountAffine,      HealthRule::kScanAge,
    HealthRule::kFirstScan,           HealthRule::kScanPairs,        HealthRule::kCamera,
    HealthRule::kPositions,           HealthRule::kStorageFree,      HealthRule::kStorageWrite,
    HealthRule::kMappingJob,          HealthRule::kMappingQueue};
inline constexpr EnumName<HealthRule> kHealthRuleNames[] = {
    {HealthRule::kRegistrationSuccess, "registration_success"}, {HealthRule::kRegistrationDrop, "registration_drop"},
    {HealthRule::kOdometryDrift, "odometry_drift"}, {HealthRule::kOdometryCorrection, "odometry_correction"},
    {HealthRule::kMountAffine, "mount_affine"}, {HealthRule::kScanAge, "scan_age"},
    {HealthRule::kFirstScan, "first_scan"}, {HealthRule::kScanPairs, "scan_pairs"}, {HealthRule::kCamera, "camera"},
    {HealthRule::kPositions, "positions"}, {HealthRule::kStorageFree, "storage_free"},
    {HealthRule::kStorageWrite, "storage_write"}, {HealthRule::kMappingJob, "mapping_job"},
    {HealthRule::kMappingQueue, "mapping_queue"}};
constexpr std::span<const EnumName<HealthRule>> EnumNames(HealthRule) { return kHealthRuleNames; }
static_assert(std::size(kHealthRuleNames) == kHealthRuleCount);
inline const char* HealthRuleName(HealthRule v) { return NameOf(v); }
inline bool ParseHealthRule(const std::string& name, HealthRule* out) { return ParseEnum(name, out); }
Component RuleComponent(HealthRule rule);      // the component the rule judges


// One level of one rule, as exported (combwatch_health_threshold{rule, level}).
struct RuleLevel {
  HealthRule rule;
  ComponentStatus level;   // kWarn or kError
  double value;
  const char* field;       // the HealthThresholds field = the config key under [health]
};
// Every numeric level the rules compare against, in rule order.
std::vector<RuleLevel> RuleLevels(const HealthThresholds& thresholds);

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
  int64_t started_ns = 0;                // when the daemon started (first_scan counts from it)
  // The best health-figure success ratio of this robot and side within
  // success_drop_window_hours before the last scan (the history), if any.
  std::optional<double> recent_best_success_ratio;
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

struct RuleVerdict {
  HealthRule rule = HealthRule::kRegistrationSuccess;
  ComponentStatus status = ComponentStatus::kOk;
  double value = std::numeric_limits<double>::quiet_NaN();  // the figure judged; NaN = none
  std::string reason;  // one human line; empty when OK with nothing to say
};

struct HealthReport {
  std::array<ComponentHealth, kComponentCount> components;  // in kAllComponents order
  std::array<RuleVerdict, kHealthRuleCount> rules;          // in kAllHealthRules order
  const ComponentHealth& Of(Component c) const { return components[static_cast<int>(c)]; }
  const RuleVerdict& Rule(HealthRule r) const { return rules[static_cast<int>(r)]; }
  bool AnyError() const;              // drives the GPIO fault line
  ComponentStatus Worst() const;      // ERROR > WARN > STALE > OK
  std::string Summary() const;        // "registration=OK odometry=WARN(...) ..." one line
};

HealthReport EvaluateHealth(const HealthInputs& inputs, const HealthThresholds& thresholds);

}  // namespace combwatch
