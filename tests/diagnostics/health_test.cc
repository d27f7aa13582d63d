// EvaluateHealth: each component's verdict and reason from its inputs.
#include <gtest/gtest.h>

#include <cmath>

#include "diagnostics/health/health.h"

namespace combwatch {
namespace {

constexpr int64_t kSecond = 1'000'000'000;

// A healthy scan that finished a minute before now; both drivers up.
HealthInputs Healthy() {
  HealthInputs in;
  in.now_ns = 1'765'000'000 * kSecond;
  in.last_scan_completed_ns = in.now_ns - 60 * kSecond;
  ScanSummary s;
  s.pairs = 40;
  s.visible_pairs = 30;
  s.success_ratio = 0.9;
  s.success_ratio_visible = 0.95;
  s.forward = {20, 0.95, {0.3, -0.1}};
  s.reverse = {20, 0.95, {-0.2, 0.1}};
  s.correction_norm = {0.5, 0.5, 0.1, 0.9, 38};
  s.affine_deviation = {0.002, 0.002, 0.001, 0.004, 38};
  in.last_scan = s;
  in.camera.up = true;
  in.positions.up = true;
  in.storage_free_bytes = 100e9;
  return in;
}

TEST(Health, HealthyInputsAreOkEverywhere) {
  const HealthReport r = EvaluateHealth(Healthy(), HealthThresholds{});
  for (const ComponentHealth& c : r.components) EXPECT_EQ(c.status, ComponentStatus::kOk) << ComponentName(c.component);
  EXPECT_FALSE(r.AnyError());
  EXPECT_EQ(r.Worst(), ComponentStatus::kOk);
  EXPECT_EQ(r.Summary(), "registration=OK odometry=OK mount=OK scanning=OK camera=OK positions=OK storage=OK mapping=OK");
}

TEST(Health, RegistrationUsesTheVisiblePairsAndBothLevels) {
  HealthInputs in = Healthy();
  in.last_scan->success_ratio_visible = 0.7;
  in.last_scan->success_ratio = 0.99;  // not the health figure while pairs were visible
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kRegistration).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kRegistration).reason, "visible-pair success ratio 0.70 < 0.80 (warn)");
  in.last_scan->success_ratio_visible = 0.4;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kRegistration).status, ComponentStatus::kError);
  EXPECT_TRUE(r.AnyError());
  // No visible pair (a bee carpet): the all-pairs ratio decides.
  in.last_scan->visible_pairs = 0;
  in.last_scan->success_ratio = 0.85;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kRegistration).status, ComponentStatus::kOk);
}

TEST(Health, OdometryDriftPerAxisAndDirectionAndMedianCorrection) {
  HealthInputs in = Healthy();
  in.last_scan->reverse.drift_px_per_step = {-1.0, 0.1};
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kOdometry).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kOdometry).reason, "drift x reverse |1.00| px/step > 0.50 (warn)");
  EXPECT_EQ(r.Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kWarn);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kOdometryDrift).value, 1.0);
  EXPECT_EQ(r.Rule(HealthRule::kOdometryCorrection).status, ComponentStatus::kOk);
  // The worst axis and direction decides, and is named.
  in.last_scan->forward.drift_px_per_step = {0, 5.5};
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kOdometry).status, ComponentStatus::kError);
  EXPECT_EQ(r.Of(Component::kOdometry).reason, "drift y forward |5.50| px/step > 1.50 (error)");
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kOdometryDrift).value, 5.5);
  // The scenario: a 1.5 % scale error, 1.92 px per 128 px step, is ERROR at the shipped levels.
  in = Healthy();
  in.last_scan->forward.drift_px_per_step = {-1.92, 0.01};
  in.last_scan->reverse.drift_px_per_step = {1.94, -0.02};
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kError);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kOdometryDrift).value, 1.94);
  in = Healthy();
  in.last_scan->correction_norm.median = 4;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kOdometry).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kOdometry).reason, "median correction 4.00 px > 2.00 (warn)");
  EXPECT_EQ(r.Rule(HealthRule::kOdometryCorrection).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kOk);
  // A direction without a successful pair has no drift figure.
  in = Healthy();
  in.last_scan->reverse = {10, 0.0, {9, 9}};
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kOdometry).status, ComponentStatus::kOk);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kOdometryDrift).value, 0.3);  // the forward direction's
  in.last_scan->forward = {10, 0.0, {9, 9}};
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_TRUE(std::isnan(r.Rule(HealthRule::kOdometryDrift).value));
  EXPECT_EQ(r.Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kOk);
}

TEST(Health, ConfiguredLevelsChangeTheVerdict) {
  HealthInputs in = Healthy();
  in.last_scan->forward.drift_px_per_step = {1.0, 0};
  HealthThresholds t;
  EXPECT_EQ(EvaluateHealth(in, t).Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kWarn);
  t.drift_px_per_step_warn = 2.0;
  t.drift_px_per_step_error = 5.0;
  EXPECT_EQ(EvaluateHealth(in, t).Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kOk);
  t.drift_px_per_step_warn = 0.2;
  t.drift_px_per_step_error = 0.8;
  EXPECT_EQ(EvaluateHealth(in, t).Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kError);
  // The exported levels are the configured ones.
  bool seen = false;
  for (const RuleLevel& l : RuleLevels(t)) {
    if (l.rule == HealthRule::kOdometryDrift && l.level == ComponentStatus::kError) {
      EXPECT_DOUBLE_EQ(l.value, 0.8);
      EXPECT_STREQ(l.field, "drift_px_per_step_error");
      seen = true;
    }
  }
  EXPECT_TRUE(seen);
}

TEST(Health, RegistrationDropAgainstTheRecentBest) {
  HealthInputs in = Healthy();  // visible ratio 0.95
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kRegistrationDrop).status, ComponentStatus::kOk);
  EXPECT_TRUE(std::isnan(r.Rule(HealthRule::kRegistrationDrop).value));
  in.recent_best_success_ratio = 1.0;
  in.last_scan->success_ratio_visible = 0.82;  // above the absolute level, 0.18 below the best
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kRegistrationSuccess).status, ComponentStatus::kOk);
  EXPECT_EQ(r.Rule(HealthRule::kRegistrationDrop).status, ComponentStatus::kWarn);
  EXPECT_NEAR(r.Rule(HealthRule::kRegistrationDrop).value, 0.18, 1e-12);
  EXPECT_EQ(r.Of(Component::kRegistration).status, ComponentStatus::kWarn);
  in.last_scan->success_ratio_visible = 0.9;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Rule(HealthRule::kRegistrationDrop).status, ComponentStatus::kOk);
}

TEST(Health, AScanThatEndedAfterNowHasJustEnded) {
  HealthInputs in = Healthy();
  in.last_scan_completed_ns = in.now_ns + 3600 * kSecond;  // the clock was set back an hour
  const HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kScanAge).status, ComponentStatus::kOk);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kScanAge).value, 0);
  EXPECT_EQ(r.Rule(HealthRule::kOdometryDrift).status, ComponentStatus::kOk);
}

TEST(Health, ScanAgeAndFirstScan) {
  constexpr int64_t kHour = 3600 * kSecond;
  HealthInputs in = Healthy();
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kScanAge).status, ComponentStatus::kOk);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kScanAge).value, 60);
  EXPECT_EQ(r.Rule(HealthRule::kFirstScan).status, ComponentStatus::kOk);
  in.now_ns = in.last_scan_completed_ns + 7 * kHour;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kScanAge).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kScanning).status, ComponentStatus::kWarn);
  in.now_ns = in.last_scan_completed_ns + 25 * kHour;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kScanAge).status, ComponentStatus::kError);
  EXPECT_EQ(r.Rule(HealthRule::kFirstScan).status, ComponentStatus::kOk);
  // No scan yet: counted from the daemon's start, never from the epoch.
  in = Healthy();
  in.last_scan.reset();
  in.started_ns = in.now_ns - 60 * kSecond;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kFirstScan).status, ComponentStatus::kOk);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kFirstScan).value, 60);
  EXPECT_EQ(r.Rule(HealthRule::kScanAge).status, ComponentStatus::kOk);
  EXPECT_EQ(r.Of(Component::kScanning).reason, "no completed scan yet");
  in.started_ns = in.now_ns - 7 * kHour;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Rule(HealthRule::kFirstScan).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kScanning).reason, "no completed scan in 25200 s > 21600 s (warn)");
  in.started_ns = in.now_ns - 25 * kHour;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Rule(HealthRule::kFirstScan).status, ComponentStatus::kError);
}

TEST(Health, EveryRuleIsReportedAndItsComponentIsTheWorstOfThem) {
  HealthInputs in = Healthy();
  in.last_scan->affine_deviation.median = 0.05;
  in.storage_free_bytes = 10e9;
  const HealthReport r = EvaluateHealth(in, HealthThresholds{});
  for (int i = 0; i < kHealthRuleCount; ++i) EXPECT_EQ(r.rules[i].rule, kAllHealthRules[i]);
  EXPECT_EQ(r.Rule(HealthRule::kMountAffine).status, ComponentStatus::kError);
  EXPECT_EQ(r.Rule(HealthRule::kStorageFree).status, ComponentStatus::kWarn);
  EXPECT_DOUBLE_EQ(r.Rule(HealthRule::kStorageFree).value, 10);
  for (Component c : kAllComponents) {
    ComponentStatus worst = ComponentStatus::kOk;
    for (const RuleVerdict& v : r.rules) {
      if (RuleComponent(v.rule) != c) continue;
      auto rank = [](ComponentStatus s) { return s == ComponentStatus::kStale ? 1 : s == ComponentStatus::kOk ? 0 : int(s) + 1; };
      if (rank(v.status) > rank(worst)) worst = v.status;
    }
    EXPECT_EQ(r.Of(c).status, worst) << ComponentName(c);
  }
}

TEST(Health, MountFromAffineDeviation) {
  HealthInputs in = Healthy();
  in.last_scan->affine_deviation.median = 0.02;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Of(Component::kMount).status, ComponentStatus::kWarn);
  in.last_scan->affine_deviation.median = 0.05;
  const HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kMount).status, ComponentStatus::kError);
  EXPECT_EQ(r.Of(Component::kMount).reason, "median affine deviation 0.0500 > 0.0300 (error)");
}

TEST(Health, ScanComponentsGoStale) {
  HealthInputs in = Healthy();
  in.last_scan.reset();
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  for (Component c : {Component::kRegistration, Component::kOdometry, Component::kMount}) {
    EXPECT_EQ(r.Of(c).status, ComponentStatus::kStale);
    EXPECT_EQ(r.Of(c).reason, "no completed scan yet");
  }
  for (HealthRule rule : {HealthRule::kRegistrationSuccess, HealthRule::kRegistrationDrop, HealthRule::kOdometryDrift,
                          HealthRule::kOdometryCorrection, HealthRule::kMountAffine}) {
    EXPECT_EQ(r.Rule(rule).status, ComponentStatus::kStale) << HealthRuleName(rule);
  }
  EXPECT_EQ(r.Of(Component::kCamera).status, ComponentStatus::kOk);
  in = Healthy();
  in.last_scan->success_ratio_visible = 0.1;  // would be ERROR, but is too old to judge
  in.now_ns = in.last_scan_completed_ns + 7 * 3600 * kSecond;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kRegistration).status, ComponentStatus::kStale);
  EXPECT_EQ(r.Of(Component::kRegistration).reason, "last scan 25200 s ago (stale after 21600 s)");
  EXPECT_EQ(r.Worst(), ComponentStatus::kWarn);  // scanning: the last scan is older than the warning level
  in = Healthy();
  in.last_scan->pairs = 3;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kMount).status, ComponentStatus::kStale);
  // ... and a scan too small to judge is not silent: the scanning component says so.
  EXPECT_EQ(r.Rule(HealthRule::kScanPairs).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Rule(HealthRule::kScanPairs).value, 3);
  EXPECT_EQ(r.Of(Component::kScanning).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Worst(), ComponentStatus::kWarn);
}

TEST(Health, DriversWarnThenErrorWhenDownTooLong) {
  HealthInputs in = Healthy();
  in.camera.up = false;
  in.camera.down_since_ns = in.now_ns - 10 * kSecond;
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kCamera).status, ComponentStatus::kWarn);
  in.camera.down_since_ns = in.now_ns - 31 * kSecond;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kCamera).status, ComponentStatus::kError);
  EXPECT_EQ(r.Of(Component::kCamera).reason, "driver down for 31 s (error after 30 s)");
  in.positions = DriverState{};  // not configured
  in.positions.configured = false;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kPositions).status, ComponentStatus::kOk);
  EXPECT_EQ(r.Of(Component::kPositions).reason, "not configured");
}

TEST(Health, AnOpenSourceThatDeliversNothingWarnsThenErrors) {
  HealthInputs in = Healthy();
  in.positions.fault = "CAN bus-off";
  in.positions.fault_since_ns = in.now_ns - 4 * kSecond;
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kPositions).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kPositions).reason, "CAN bus-off for 4 s (error after 30 s)");
  EXPECT_FALSE(r.AnyError());
  in.positions.fault_since_ns = in.now_ns - 45 * kSecond;
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kPositions).status, ComponentStatus::kError);
  EXPECT_TRUE(r.AnyError());
  in.positions.fault.clear();
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Of(Component::kPositions).status, ComponentStatus::kOk);
}

TEST(Health, StorageAndMapping) {
  HealthInputs in = Healthy();
  in.storage_free_bytes = 10e9;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Of(Component::kStorage).status, ComponentStatus::kWarn);
  in.storage_free_bytes = 1e9;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Of(Component::kStorage).status, ComponentStatus::kError);
  in = Healthy();
  in.storage_write_failed = true;
  in.storage_error = "scans/x.partial/frames/0001.png: No space left on device";
  HealthReport r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kStorage).status, ComponentStatus::kError);
  EXPECT_EQ(r.Of(Component::kStorage).reason, "write failed: scans/x.partial/frames/0001.png: No space left on device");
  in = Healthy();
  in.last_mapping_job_failed = true;
  in.mapping_error = "combwatch map exited 1";
  r = EvaluateHealth(in, HealthThresholds{});
  EXPECT_EQ(r.Of(Component::kMapping).status, ComponentStatus::kWarn);
  EXPECT_EQ(r.Of(Component::kMapping).reason, "last mapping job failed: combwatch map exited 1");
  in = Healthy();
  in.mapping_queue_depth = 6;
  EXPECT_EQ(EvaluateHealth(in, HealthThresholds{}).Of(Component::kMapping).status, ComponentStatus::kWarn);
}

TEST(Health, ThresholdsValidate) {
  std::string why;
  EXPECT_TRUE(HealthThresholds{}.IsValid(&why)) << why;
  EXPECT_TRUE(HealthThresholds{}.Problems().empty());
  HealthThresholds t;
  t.success_ratio_error = 0.9;  // above warn: lower is worse
  EXPECT_FALSE(t.IsValid(&why));
  EXPECT_EQ(why, "success_ratio_error: must be <= success_ratio_warn (0.8): a ratio is worse when lower (got 0.9)");
  t = {};
  t.drift_px_per_step_warn = 6;
  EXPECT_FALSE(t.IsValid(&why));
  EXPECT_EQ(why, "drift_px_per_step_error: must be >= drift_px_per_step_warn (6) (got 1.5)");
  t = {};
  t.affine_deviation_error = -1;
  EXPECT_FALSE(t.IsValid(&why));
  t = {};
  t.storage_free_gb_error = 50;
  EXPECT_FALSE(t.IsValid(&why));
  EXPECT_EQ(t.Problems().front().first, "storage_free_gb_error");
  t = {};
  t.seconds_without_scan_warn = 0;
  EXPECT_FALSE(t.IsValid(&why));
  t = {};
  t.min_pairs = 0;
  EXPECT_FALSE(t.IsValid(&why));
  t = {};
  t.success_drop_window_hours = 0;
  EXPECT_FALSE(t.IsValid(&why));
  t.success_drop_window_hours = 1e9;  // would overflow the window in ns
  EXPECT_FALSE(t.IsValid(&why));
  EXPECT_EQ(why, "success_drop_window_hours: must be > 0 and <= 8760 (a year) (got 1000000000)");
  t = {};
  t.seconds_without_scan_warn = -1;  // one problem per key
  EXPECT_EQ(t.Problems().size(), 1u);
}

TEST(Health, NamesRoundTrip) {
  for (Component c : kAllComponents) {
    Component back;
    ASSERT_TRUE(ParseComponent(ComponentName(c), &back));
    EXPECT_EQ(back, c);
  }
  Component c;
  EXPECT_FALSE(ParseComponent("gantry", &c));
  for (HealthRule rule : kAllHealthRules) {
    HealthRule back;
    ASSERT_TRUE(ParseHealthRule(HealthRuleName(rule), &back));
    EXPECT_EQ(back, rule);
  }
  EXPECT_STREQ(ComponentStatusName(ComponentStatus::kStale), "STALE");
}

}  // namespace
}  // namespace combwatch
