# promtool test rules: every alert of diagnostics/alerts/combwatch.rules.yml
# fires on a bad series and stays silent on a good one.
rule_files:
  - ../../diagnostics/alerts/combwatch.rules.yml
evaluation_interval: 1m
tests:
  - name: drift above 2 and 5 px/step
    interval: 1m
    input_series:
      - series: 'combwatch_scan_drift_pixels_per_step{robot="r1",side="A",axis="x",direction="forward"}'
        values: '-2.5x10'
      - series: 'combwatch_scan_drift_pixels_per_step{robot="r1",side="A",axis="y",direction="reverse"}'
        values: '6x10'
      - series: 'combwatch_scan_drift_pixels_per_step{robot="r1",side="A",axis="x",direction="reverse"}'
        values: '0.4x10'
    alert_rule_test:
      - eval_time: 5m
        alertname: CombwatchOdometryDrift
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, axis: x, direction: forward}
            exp_annotations:
              summary: "r1 side A: odometry drifts 2.50 px/step (x, forward)"
              description: "The mean correction per gantry step is above 2 px: the encoder, belt or mm_to_px calibration is off on this axis and direction."
          - exp_labels: {severity: warning, robot: r1, side: A, axis: y, direction: reverse}
            exp_annotations:
              summary: "r1 side A: odometry drifts 6.00 px/step (y, reverse)"
              description: "The mean correction per gantry step is above 2 px: the encoder, belt or mm_to_px calibration is off on this axis and direction."
      - eval_time: 5m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, axis: y, direction: reverse}
            exp_annotations:
              summary: "r1 side A: odometry drifts 6.00 px/step (y, reverse)"

  - name: affine deviation
    interval: 1m
    input_series:
      - series: 'combwatch_scan_affine_deviation{robot="r1",side="A",stat="median"}'
        values: '0.002x5 0.015x5 0.04x5'
    alert_rule_test:
      - eval_time: 3m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 8m
        alertname: CombwatchAffineDeviation
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, stat: median}
            exp_annotations:
              summary: "r1 side A: median affine deviation 0.0150"
              description: "Neighbouring frames are rotated, scaled or sheared against each other: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
      - eval_time: 8m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 13m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, stat: median}
            exp_annotations:
              summary: "r1 side A: median affine deviation 0.0400"

  - name: intra-row success low, and dropping from a good level
    interval: 1h
    input_series:
      # side A: good for a day, then focus is lost (0.95 -> 0.78 -> 0.4)
      - series: 'combwatch_scan_registration_success_ratio{robot="r1",side="A",kind="intra_visible"}'
        values: '0.95x24 0.78x4 0.4x4'
      # side B: steady at 0.9; the all-pairs kind is never alerted on
      - series: 'combwatch_scan_registration_success_ratio{robot="r1",side="B",kind="intra_visible"}'
        values: '0.9x32'
      - series: 'combwatch_scan_registration_success_ratio{robot="r1",side="B",kind="intra"}'
        values: '0.3x32'
    alert_rule_test:
      - eval_time: 20h
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 20h
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 26h
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, kind: intra_visible}
            exp_annotations:
              summary: "r1 side A: intra-row success 78%"
              description: "Fewer visible neighbouring frames register: focus loss, vibration, motion blur, or propolis / dirt on the glass."
      - eval_time: 26h
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, kind: intra_visible}
            exp_annotations:
              summary: "r1 side A: intra-row success dropped by 17%"
              description: "Registration got worse than this hive's recent best: check focus, vibration and the glass (propolis)."
      - eval_time: 26h
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 30h
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, kind: intra_visible}
            exp_annotations:
              summary: "r1 side A: intra-row success 40%"

  - name: no scan for too long
    interval: 1m
    input_series:
      # a scan completed at t = 0 (Unix time 0 in promtool's clock), none since
      - series: 'combwatch_scan_completed_timestamp_seconds{robot="r1",side="A"}'
        values: '0x600'
    alert_rule_test:
      - eval_time: 5h
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7h
        alertname: CombwatchNoRecentScan
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A}
            exp_annotations:
              summary: "r1 side A: no completed scan for 7h 0m 0s"

  - name: daemon up without any scan
    interval: 1m
    input_series:
      - series: 'combwatch_build_info{robot="r2",side="unknown",version="0.1.0"}'
        values: '1x600'
      - series: 'combwatch_build_info{robot="r1",side="unknown",version="0.1.0"}'
        values: '1x600'
      - series: 'combwatch_scan_completed_timestamp_seconds{robot="r1",side="A"}'
        values: '0x600'
    alert_rule_test:
      - eval_time: 5h
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7h
        alertname: CombwatchNoScanYet
        exp_alerts:
          - exp_labels: {severity: warning, robot: r2, side: unknown, version: 0.1.0}
            exp_annotations:
              summary: "r2: combwatchd 0.1.0 has completed no scan in 6 h"

  - name: driver down for a minute
    interval: 15s
    input_series:
      - series: 'combwatch_driver_up{robot="r1",side="unknown",driver="camera"}'
        values: '1x8 0x12'
      - series: 'combwatch_driver_up{robot="r1",side="unknown",driver="positions"}'
        values: '1x20'
    alert_rule_test:
      - eval_time: 2m30s
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 3m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 4m30s
        alertname: CombwatchDriverDown
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: unknown, driver: camera}
            exp_annotations:
              summary: "r1: driver camera down"
              description: "The camera driver is not delivering (camera unplugged, control lost, CAN bus off); the daemon reconnects with backoff."

  - name: component health ERROR
    interval: 1m
    input_series:
      - series: 'combwatch_component_status{robot="r1",side="unknown",component="mount"}'
        values: '0x3 1x3 2x3'
      - series: 'combwatch_component_status{robot="r1",side="unknown",component="registration"}'
        values: '3x9'
    alert_rule_test:
      - eval_time: 6m
        alertname: CombwatchComponentError
        exp_alerts: []
      - eval_time: 9m
        alertname: CombwatchComponentError
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: unknown, component: mount}
            exp_annotations:
              summary: "r1: mount health is ERROR"
