# Prometheus alert rules for combwatchd (docs/metrics.md, "Thresholds: from
# the config to the alerts").
#
# No threshold lives in this file. combwatchd judges every health rule itself
# with the levels of its [health] section (diagnostics/health/health.h, the
# shipped defaults in systemd/combwatchd.toml) and exports, per rule:
#   combwatch_health_rule_status{component,rule}  0 OK, 1 WARN, 2 ERROR, 3 STALE
#   combwatch_health_rule_value{component,rule}   the figure it judged
#   combwatch_health_threshold{component,rule,level="warn|error"}  the levels in force
# A rule's WARN raises its warning alert and its ERROR the critical one, so an
# alert fires exactly when the daemon (the gauge, the GPIO fault line, the
# history) says so, and a config change or a SIGHUP reload changes what alerts.
# Every series of one daemon carries the same robot and side labels (its
# [labels], else its first replayed scan's, else "unknown"), and no rule joins
# series across metrics by label, so the rules hold whether [labels] is set
# or not. STALE (no scan yet, the last scan too old or too small for a
# verdict) raises no scan-figure alert: CombwatchNoScanYet and
# CombwatchNoRecentScan say why.
# The alerts on a scan's figures carry `report`: the URL of that scan's
# report on the daemon's endpoint (docs/report.md), http://INSTANCE/scans/ID/,
# with ID from combwatch_scan_info of the same instance, robot and side
# (path-encoded; a query in the annotation only, the alert itself joins
# nothing) and INSTANCE the address
# Prometheus scrapes the daemon at. Behind a proxy, or where the operator's
# browser reaches the daemon elsewhere, relabel `instance` or edit the URL.
# Tested by tests/metrics/combwatch.rules.test.yml (promtool test rules) and,
# against a real Prometheus scraping combwatchd, by tests/combwatchd/alerts_test.cc.
groups:
  - name: combwatch
    rules:
      - alert: CombwatchRegistrationSuccessLow
        expr: combwatch_health_rule_value{rule="registration_success"} and combwatch_health_rule_status{rule="registration_success"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success {{ $value | humanizePercentage }}"
          description: "Fewer visible neighbouring frames register than health.success_ratio_warn: focus loss, vibration, motion blur, or propolis / dirt on the glass."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchRegistrationSuccessCritical
        expr: combwatch_health_rule_value{rule="registration_success"} and combwatch_health_rule_status{rule="registration_success"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success {{ $value | humanizePercentage }}"
          description: "Fewer visible neighbouring frames register than health.success_ratio_error: focus loss, vibration, motion blur, or propolis / dirt on the glass."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchRegistrationSuccessDropping
        expr: combwatch_health_rule_value{rule="registration_drop"} and combwatch_health_rule_status{rule="registration_drop"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: intra-row success {{ $value | humanizePercentage }} below its recent best"
          description: "The last scan registers worse than this hive's best scan of the last health.success_drop_window_hours, by more than health.success_drop_warn, even if still above the absolute level: check focus, vibration and the glass (propolis)."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchOdometryDrift
        expr: combwatch_health_rule_value{rule="odometry_drift"} and combwatch_health_rule_status{rule="odometry_drift"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: odometry drifts {{ $value | printf \"%.2f\" }} px/step"
          description: "The mean correction per gantry step is above health.drift_px_per_step_warn on some axis and direction (combwatch_scan_drift_pixels_per_step says which): the encoder, belt or mm_to_px calibration is off."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchOdometryDriftCritical
        expr: combwatch_health_rule_value{rule="odometry_drift"} and combwatch_health_rule_status{rule="odometry_drift"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: odometry drifts {{ $value | printf \"%.2f\" }} px/step"
          description: "The mean correction per gantry step is above health.drift_px_per_step_error on some axis and direction (combwatch_scan_drift_pixels_per_step says which): the encoder, belt or mm_to_px calibration is off."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchOdometryCorrection
        expr: combwatch_health_rule_value{rule="odometry_correction"} and combwatch_health_rule_status{rule="odometry_correction"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median odometry correction {{ $value | printf \"%.2f\" }} px"
          description: "The gantry's reported steps are off from the measured ones by more than health.correction_px_warn (median): backlash, a slipping belt or a loose encoder."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchOdometryCorrectionCritical
        expr: combwatch_health_rule_value{rule="odometry_correction"} and combwatch_health_rule_status{rule="odometry_correction"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median odometry correction {{ $value | printf \"%.2f\" }} px"
          description: "The gantry's reported steps are off from the measured ones by more than health.correction_px_error (median): backlash, a slipping belt or a loose encoder."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchAffineDeviation
        expr: combwatch_health_rule_value{rule="mount_affine"} and combwatch_health_rule_status{rule="mount_affine"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median affine deviation {{ $value | printf \"%.4f\" }}"
          description: "Neighbouring frames are rotated, scaled or sheared against each other beyond health.affine_deviation_warn: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchAffineDeviationCritical
        expr: combwatch_health_rule_value{rule="mount_affine"} and combwatch_health_rule_status{rule="mount_affine"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: median affine deviation {{ $value | printf \"%.4f\" }}"
          description: "Neighbouring frames are rotated, scaled or sheared against each other beyond health.affine_deviation_error: a loose mount or a tilted camera. See combwatch_scan_rotation_radians, _scale_deviation, _shear."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchNoRecentScan
        expr: combwatch_health_rule_value{rule="scan_age"} and combwatch_health_rule_status{rule="scan_age"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: no completed scan for {{ $value | humanizeDuration }}"
          description: "The last completed scan is older than health.seconds_without_scan_warn: the scan schedule, the gantry or the camera stopped."
      - alert: CombwatchNoRecentScanCritical
        expr: combwatch_health_rule_value{rule="scan_age"} and combwatch_health_rule_status{rule="scan_age"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: no completed scan for {{ $value | humanizeDuration }}"
          description: "The last completed scan is older than health.seconds_without_scan_error: the scan schedule, the gantry or the camera stopped."
      - alert: CombwatchNoScanYet
        expr: combwatch_health_rule_value{rule="first_scan"} and combwatch_health_rule_status{rule="first_scan"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: combwatchd up {{ $value | humanizeDuration }} without a completed scan"
          description: "Neither this run nor the history has a completed scan, for longer than health.seconds_without_scan_warn: check the scan-active signal (CAN control frame or GPIO line) and the camera."
      - alert: CombwatchNoScanYetCritical
        expr: combwatch_health_rule_value{rule="first_scan"} and combwatch_health_rule_status{rule="first_scan"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: combwatchd up {{ $value | humanizeDuration }} without a completed scan"
          description: "Neither this run nor the history has a completed scan, for longer than health.seconds_without_scan_error: check the scan-active signal (CAN control frame or GPIO line) and the camera."
      - alert: CombwatchScanTooSmall
        expr: combwatch_health_rule_value{rule="scan_pairs"} and combwatch_health_rule_status{rule="scan_pairs"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: the last scan had {{ $value }} adjacent pairs, too few to judge"
          description: "Fewer than health.min_pairs adjacent pairs: the scan figures are STALE. Frames without bracketing position reports (CAN ids, DBC, interface) or a scan cut short; journalctl -u combwatchd COMPONENT=recorder says which."
          report: '{{ with printf "combwatch_scan_info{instance=%q,robot=%q,side=%q}" $labels.instance $labels.robot $labels.side | query }}http://{{ $labels.instance }}/scans/{{ . | first | label "scan_id" | urlquery | reReplaceAll "\\+" "%20" }}/{{ end }}'
      - alert: CombwatchDriverDown
        # WARN (down or silent for less than health.driver_down_seconds) is a
        # reconnect in progress: no alert until it lasts.
        expr: combwatch_health_rule_value{rule=~"camera|positions"} and combwatch_health_rule_status{rule=~"camera|positions"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: {{ $labels.rule }} down or silent for {{ $value | humanizeDuration }}"
          description: "The {{ $labels.rule }} source has not delivered for longer than health.driver_down_seconds (camera unplugged, CAN bus-off, no position report during a scan); the daemon keeps reconnecting with backoff."
      - alert: CombwatchGpioDown
        # The GPIO lines are how the daemon signals a fault locally, so they
        # have no health rule of their own: the driver's state is the verdict.
        expr: combwatch_driver_up{driver="gpio"} == 0
        for: 1m
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: the GPIO lines cannot be opened"
          description: "The scan-active input and the fault output (gpio.chip, gpio.*_line) are not available: the local fault light says nothing. journalctl -u combwatchd COMPONENT=gpio has the error."
      - alert: CombwatchStorageLow
        expr: combwatch_health_rule_value{rule="storage_free"} and combwatch_health_rule_status{rule="storage_free"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: {{ $value | printf \"%.1f\" }} GB free in the state directory"
          description: "Below health.storage_free_gb_warn: lower retention.keep_scans / retention.max_gb or add disk."
      - alert: CombwatchStorageLowCritical
        expr: combwatch_health_rule_value{rule="storage_free"} and combwatch_health_rule_status{rule="storage_free"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: {{ $value | printf \"%.1f\" }} GB free in the state directory"
          description: "Below health.storage_free_gb_error: the next scans may not fit. Lower retention.keep_scans / retention.max_gb or add disk."
      - alert: CombwatchStorageWriteFailed
        expr: combwatch_health_rule_status{rule="storage_write"} == 2
        labels:
          severity: critical
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: a spool write failed or the history cannot be opened"
          description: "Recording stops until the disk accepts writes again; journalctl -u combwatchd COMPONENT=storage has the error."
      - alert: CombwatchMappingJobFailed
        expr: combwatch_health_rule_status{rule="mapping_job"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: the last mapping job failed"
          description: "combwatch history shows the job's error; it is retried up to its attempt limit."
      - alert: CombwatchMappingQueueDeep
        expr: combwatch_health_rule_value{rule="mapping_queue"} and combwatch_health_rule_status{rule="mapping_queue"} == 1
        labels:
          severity: warning
        annotations:
          summary: "{{ $labels.robot }} side {{ $labels.side }}: {{ $value }} mapping jobs queued"
          description: "More than health.mapping_queue_warn jobs wait: mapping is slower than scanning."
