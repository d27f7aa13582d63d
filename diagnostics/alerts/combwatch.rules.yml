# Prometheus alert rules for combwatchd (docs/metrics.md). Thresholds are the
# HealthThresholds defaults (diagnostics/health/health.h); change both together.
# Per-scan gauges hold the last completed scan of each robot and side, so a rule
# fires from the scan that crossed the line until a better scan replaces it.
# Tested by tests/metrics/combwatch.rules.test.yml (promtool test rules).
groups:
  - name: combwatch
    rules:
      - alert: CombwatchOdometryDrift
        expr: abs(combwatch_scan_drift_pixels_per_step) > 2
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: odometry drifts {{ $value | printf \"%.2f\" }} px/step ({{ $labels.axis }}, {{ $labels.direction }})"
          description: "The mean correction per gantry step is above 2 px: the encoder, belt or mm_to_px calibration is off on this axis and direction."
      - alert: CombwatchOdometryDriftCritical
        expr: abs(combwatch_scan_drift_pixels_per_step) > 5
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: odometry drifts {{ $value | printf \"%.2f\" }} px/step ({{ $labels.axis }}, {{ $labels.direction }})"
      - alert: CombwatchAffineDeviation
        expr: combwatch_scan_affine_deviation{stat="median"} > 0.01
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median affine deviation {{ $value | printf \"%.4f\" }}"
          description: "Neighbouring frames are rotated, scaled or sheared against each other: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
      - alert: CombwatchAffineDeviationCritical
        expr: combwatch_scan_affine_deviation{stat="median"} > 0.03
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median affine deviation {{ $value | printf \"%.4f\" }}"
      - alert: CombwatchRegistrationSuccessLow
        expr: combwatch_scan_registration_success_ratio{kind="intra_visible"} < 0.8
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success {{ $value | humanizePercentage }}"
          description: "Fewer visible neighbouring frames register: focus loss, vibration, motion blur, or propolis / dirt on the glass."
      - alert: CombwatchRegistrationSuccessCritical
        expr: combwatch_scan_registration_success_ratio{kind="intra_visible"} < 0.5
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success {{ $value | humanizePercentage }}"
      - alert: CombwatchRegistrationSuccessDropping
        # The last scan is 15 points below the best scan of the last 3 days,
        # even if still above the absolute threshold.
        expr: >
          max_over_time(combwatch_scan_registration_success_ratio{kind="intra_visible"}[3d])
            - combwatch_scan_registration_success_ratio{kind="intra_visible"} > 0.15
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success dropped by {{ $value | humanizePercentage }}"
          description: "Registration got worse than this hive's recent best: check focus, vibration and the glass (propolis)."
      - alert: CombwatchNoRecentScan
        expr: time() - combwatch_scan_completed_timestamp_seconds > 6 * 3600
        for: 5m
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: no completed scan for {{ $value | humanizeDuration }}"
      - alert: CombwatchNoScanYet
        # The daemon is up but has never completed a scan for this robot.
        expr: combwatch_build_info unless on (robot) combwatch_scan_completed_timestamp_seconds
        for: 6h
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }}: combwatchd {{ $labels.version }} has completed no scan in 6 h"
      - alert: CombwatchDriverDown
        expr: combwatch_driver_up == 0
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }}: driver {{ $labels.driver }} down"
          description: "The {{ $labels.driver }} driver is not delivering (camera unplugged, control lost, CAN bus off); the daemon reconnects with backoff."
      - alert: CombwatchComponentError
        expr: combwatch_component_status == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }}: {{ $labels.component }} health is ERROR"
