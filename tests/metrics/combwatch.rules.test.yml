# promtool test rules: each alert of diagnostics/alerts/combwatch.rules.yml
# fires while the daemon rates its rule at the alert's severity, and only
# then; OK (0), the other level and STALE (3) stay silent, and while it
# fires no other alert does. Written by tests/metrics/make_rules_test.py:
# edit that and run it again.
rule_files:
  - ../../diagnostics/alerts/combwatch.rules.yml
evaluation_interval: 1m
tests:
  - name: CombwatchRegistrationSuccessLow on registration_success status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="registration",rule="registration_success",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="registration",rule="registration_success",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.7x4 0.7x4 0.7x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: registration, rule: registration_success, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: intra-row success 70%"
              description: "Fewer visible neighbouring frames register than health.success_ratio_warn: focus loss, vibration, motion blur, or propolis / dirt on the glass."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchRegistrationSuccessCritical on registration_success status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="registration",rule="registration_success",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="registration",rule="registration_success",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.4x4 0.4x4 0.4x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: registration, rule: registration_success, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: intra-row success 40%"
              description: "Fewer visible neighbouring frames register than health.success_ratio_error: focus loss, vibration, motion blur, or propolis / dirt on the glass."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchRegistrationSuccessDropping on registration_drop status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="registration",rule="registration_drop",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="registration",rule="registration_drop",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.2x4 0.2x4 0.2x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: registration, rule: registration_drop, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: intra-row success 20% below its recent best"
              description: "The last scan registers worse than this hive's best scan of the last health.success_drop_window_hours, by more than health.success_drop_warn, even if still above the absolute level: check focus, vibration and the glass (propolis)."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchOdometryDrift on odometry_drift status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="odometry",rule="odometry_drift",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="odometry",rule="odometry_drift",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.92x4 0.92x4 0.92x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: odometry, rule: odometry_drift, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: odometry drifts 0.92 px/step"
              description: "The mean correction per gantry step is above health.drift_px_per_step_warn on some axis and direction (combwatch_scan_drift_pixels_per_step says which): the encoder, belt or mm_to_px calibration is off."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchOdometryDriftCritical on odometry_drift status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="odometry",rule="odometry_drift",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="odometry",rule="odometry_drift",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1.92x4 1.92x4 1.92x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: odometry, rule: odometry_drift, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: odometry drifts 1.92 px/step"
              description: "The mean correction per gantry step is above health.drift_px_per_step_error on some axis and direction (combwatch_scan_drift_pixels_per_step says which): the encoder, belt or mm_to_px calibration is off."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchOdometryCorrection on odometry_correction status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="odometry",rule="odometry_correction",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="odometry",rule="odometry_correction",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2.5x4 2.5x4 2.5x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: odometry, rule: odometry_correction, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: median odometry correction 2.50 px"
              description: "The gantry's reported steps are off from the measured ones by more than health.correction_px_warn (median): backlash, a slipping belt or a loose encoder."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchOdometryCorrectionCritical on odometry_correction status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="odometry",rule="odometry_correction",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="odometry",rule="odometry_correction",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 6x4 6x4 6x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: odometry, rule: odometry_correction, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: median odometry correction 6.00 px"
              description: "The gantry's reported steps are off from the measured ones by more than health.correction_px_error (median): backlash, a slipping belt or a loose encoder."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchAffineDeviation on mount_affine status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="mount",rule="mount_affine",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="mount",rule="mount_affine",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.015x4 0.015x4 0.015x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: mount, rule: mount_affine, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: median affine deviation 0.0150"
              description: "Neighbouring frames are rotated, scaled or sheared against each other beyond health.affine_deviation_warn: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchAffineDeviationCritical on mount_affine status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="mount",rule="mount_affine",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="mount",rule="mount_affine",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 0.04x4 0.04x4 0.04x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: mount, rule: mount_affine, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: median affine deviation 0.0400"
              description: "Neighbouring frames are rotated, scaled or sheared against each other beyond health.affine_deviation_error: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchNoRecentScan on scan_age status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="scanning",rule="scan_age",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="scanning",rule="scan_age",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 30000x4 30000x4 30000x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: scanning, rule: scan_age, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: no completed scan for 8h 20m 0s"
              description: "The last completed scan is older than health.seconds_without_scan_warn: the scan schedule, the gantry or the camera stopped."
      - eval_time: 12m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchNoRecentScanCritical on scan_age status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="scanning",rule="scan_age",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="scanning",rule="scan_age",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 90000x4 90000x4 90000x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: scanning, rule: scan_age, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: no completed scan for 1d 1h 0m 0s"
              description: "The last completed scan is older than health.seconds_without_scan_error: the scan schedule, the gantry or the camera stopped."
      - eval_time: 12m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchNoScanYet on first_scan status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="scanning",rule="first_scan",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="scanning",rule="first_scan",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 30000x4 30000x4 30000x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: scanning, rule: first_scan, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: combwatchd up 8h 20m 0s without a completed scan"
              description: "Neither this run nor the history has a completed scan, for longer than health.seconds_without_scan_warn: check the scan-active signal (CAN control frame or GPIO line) and the camera."
      - eval_time: 12m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchNoScanYetCritical on first_scan status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="scanning",rule="first_scan",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="scanning",rule="first_scan",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 90000x4 90000x4 90000x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: scanning, rule: first_scan, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: combwatchd up 1d 1h 0m 0s without a completed scan"
              description: "Neither this run nor the history has a completed scan, for longer than health.seconds_without_scan_error: check the scan-active signal (CAN control frame or GPIO line) and the camera."
      - eval_time: 12m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchScanTooSmall on scan_pairs status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="scanning",rule="scan_pairs",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="scanning",rule="scan_pairs",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 3x4 3x4 3x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: scanning, rule: scan_pairs, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: the last scan had 3 adjacent pairs, too few to judge"
              description: "Fewer than health.min_pairs adjacent pairs: the scan figures are STALE. Frames without bracketing position reports (CAN ids, DBC, interface) or a scan cut short; journalctl -u combwatchd COMPONENT=recorder says which."
              report: "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"
      - eval_time: 12m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchDriverDown on camera status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="camera",rule="camera",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="camera",rule="camera",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 45x4 45x4 45x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: camera, rule: camera, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: camera down or silent for 45s"
              description: "The camera source has not delivered for longer than health.driver_down_seconds (camera unplugged, CAN bus-off, no position report during a scan); the daemon keeps reconnecting with backoff."
      - eval_time: 12m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchDriverDown on positions status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="positions",rule="positions",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="positions",rule="positions",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 120x4 120x4 120x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: positions, rule: positions, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: positions down or silent for 2m 0s"
              description: "The positions source has not delivered for longer than health.driver_down_seconds (camera unplugged, CAN bus-off, no position report during a scan); the daemon keeps reconnecting with backoff."
      - eval_time: 12m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchStorageLow on storage_free status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="storage",rule="storage_free",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="storage",rule="storage_free",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 12.5x4 12.5x4 12.5x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: storage, rule: storage_free, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: 12.5 GB free in the state directory"
              description: "Below health.storage_free_gb_warn: lower retention.keep_scans / retention.max_gb or add disk."
      - eval_time: 12m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchStorageLowCritical on storage_free status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="storage",rule="storage_free",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="storage",rule="storage_free",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2.25x4 2.25x4 2.25x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: storage, rule: storage_free, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: 2.2 GB free in the state directory"
              description: "Below health.storage_free_gb_error: the next scans may not fit. Lower retention.keep_scans / retention.max_gb or add disk."
      - eval_time: 12m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchStorageWriteFailed on storage_write status 2
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="storage",rule="storage_write",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 2x4 1x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="storage",rule="storage_write",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 1x4 1x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, component: storage, rule: storage_write, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: a spool write failed or the history cannot be opened"
              description: "Recording stops until the disk accepts writes again; journalctl -u combwatchd COMPONENT=storage has the error."
      - eval_time: 12m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
  - name: CombwatchMappingJobFailed on mapping_job status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="mapping",rule="mapping_job",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="mapping",rule="mapping_job",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 1x4 1x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: mapping, rule: mapping_job, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: the last mapping job failed"
              description: "combwatch history shows the job's error; it is retried up to its attempt limit."
      - eval_time: 12m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchMappingQueueDeep on mapping_queue status 1
    interval: 1m
    input_series:
      - series: 'combwatch_health_rule_status{robot="r1",side="A",component="mapping",rule="mapping_queue",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 1x4 2x4 3x4'
      - series: 'combwatch_health_rule_value{robot="r1",side="A",component="mapping",rule="mapping_queue",instance="127.0.0.1:9464",job="combwatch"}'
        values: '0x4 7x4 7x4 7x4'
      - series: 'combwatch_scan_info{robot="r1",side="A",scan_id="hive r1-A-20261218T101500Z-3",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x19'
    alert_rule_test:
      - eval_time: 2m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingQueueDeep
        exp_alerts:
          - exp_labels: {severity: warning, robot: r1, side: A, component: mapping, rule: mapping_queue, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: 7 mapping jobs queued"
              description: "More than health.mapping_queue_warn jobs wait: mapping is slower than scanning."
      - eval_time: 12m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 17m
        alertname: CombwatchMappingQueueDeep
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviation
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchAffineDeviationCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchDriverDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchMappingJobFailed
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScan
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoRecentScanCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYet
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchNoScanYetCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrection
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryCorrectionCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDrift
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchOdometryDriftCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessDropping
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchRegistrationSuccessLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchScanTooSmall
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLow
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageLowCritical
        exp_alerts: []
      - eval_time: 7m
        alertname: CombwatchStorageWriteFailed
        exp_alerts: []
  - name: CombwatchGpioDown
    interval: 1m
    input_series:
      - series: 'combwatch_driver_up{robot="r1",side="A",driver="gpio",instance="127.0.0.1:9464",job="combwatch"}'
        values: '1x4 0x9 1x5'
    alert_rule_test:
      - eval_time: 3m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 5m
        alertname: CombwatchGpioDown
        exp_alerts: []
      - eval_time: 8m
        alertname: CombwatchGpioDown
        exp_alerts:
          - exp_labels: {severity: critical, robot: r1, side: A, driver: gpio, instance: "127.0.0.1:9464", job: combwatch}
            exp_annotations:
              summary: "r1 side A: the GPIO lines cannot be opened"
              description: "The scan-active input and the fault output (gpio.chip, gpio.*_line) are not available: the local fault light says nothing. journalctl -u combwatchd COMPONENT=gpio has the error."
      - eval_time: 16m
        alertname: CombwatchGpioDown
        exp_alerts: []
