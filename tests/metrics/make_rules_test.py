#!/usr/bin/env python3
"""Writes tests/metrics/combwatch.rules.test.yml, the promtool unit tests of
diagnostics/alerts/combwatch.rules.yml: each alert fires while the daemon
rates its rule at the alert's severity (combwatch_health_rule_status), with
the rule's figure in the summary, and stays silent on OK, on the other level
and on STALE; while it fires, no other alert does.

    python3 tests/metrics/make_rules_test.py && promtool test rules tests/metrics/combwatch.rules.test.yml
    python3 tests/metrics/make_rules_test.py --check   # tests/metrics/check_rules.sh: is the file current?
"""
import os
import re
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
RULES = os.path.join(HERE, "..", "..", "diagnostics", "alerts", "combwatch.rules.yml")

# alert, rule, component, status it fires on, severity, figure, expected summary
ALERTS = [
    ("CombwatchRegistrationSuccessLow", "registration_success", "registration", 1, "warning", 0.7,
     "r1 side A: intra-row success 70%"),
    ("CombwatchRegistrationSuccessCritical", "registration_success", "registration", 2, "critical", 0.4,
     "r1 side A: intra-row success 40%"),
    ("CombwatchRegistrationSuccessDropping", "registration_drop", "registration", 1, "warning", 0.2,
     "r1 side A: intra-row success 20% below its recent best"),
    ("CombwatchOdometryDrift", "odometry_drift", "odometry", 1, "warning", 0.92,
     "r1 side A: odometry drifts 0.92 px/step"),
    ("CombwatchOdometryDriftCritical", "odometry_drift", "odometry", 2, "critical", 1.92,
     "r1 side A: odometry drifts 1.92 px/step"),
    ("CombwatchOdometryCorrection", "odometry_correction", "odometry", 1, "warning", 2.5,
     "r1 side A: median odometry correction 2.50 px"),
    ("CombwatchOdometryCorrectionCritical", "odometry_correction", "odometry", 2, "critical", 6,
     "r1 side A: median odometry correction 6.00 px"),
    ("CombwatchAffineDeviation", "mount_affine", "mount", 1, "warning", 0.015,
     "r1 side A: median affine deviation 0.0150"),
    ("CombwatchAffineDeviationCritical", "mount_affine", "mount", 2, "critical", 0.04,
     "r1 side A: median affine deviation 0.0400"),
    ("CombwatchNoRecentScan", "scan_age", "scanning", 1, "warning", 30000,
     "r1 side A: no completed scan for 8h 20m 0s"),
    ("CombwatchNoRecentScanCritical", "scan_age", "scanning", 2, "critical", 90000,
     "r1 side A: no completed scan for 1d 1h 0m 0s"),
    ("CombwatchNoScanYet", "first_scan", "scanning", 1, "warning", 30000,
     "r1 side A: combwatchd up 8h 20m 0s without a completed scan"),
    ("CombwatchNoScanYetCritical", "first_scan", "scanning", 2, "critical", 90000,
     "r1 side A: combwatchd up 1d 1h 0m 0s without a completed scan"),
    ("CombwatchScanTooSmall", "scan_pairs", "scanning", 1, "warning", 3,
     "r1 side A: the last scan had 3 adjacent pairs, too few to judge"),
    ("CombwatchDriverDown", "camera", "camera", 2, "critical", 45,
     "r1 side A: camera down or silent for 45s"),
    ("CombwatchDriverDown", "positions", "positions", 2, "critical", 120,
     "r1 side A: positions down or silent for 2m 0s"),
    ("CombwatchStorageLow", "storage_free", "storage", 1, "warning", 12.5,
     "r1 side A: 12.5 GB free in the state directory"),
    ("CombwatchStorageLowCritical", "storage_free", "storage", 2, "critical", 2.25,
     "r1 side A: 2.2 GB free in the state directory"),
    ("CombwatchStorageWriteFailed", "storage_write", "storage", 2, "critical", 1,
     "r1 side A: a spool write failed or the history cannot be opened"),
    ("CombwatchMappingJobFailed", "mapping_job", "mapping", 1, "warning", 1,
     "r1 side A: the last mapping job failed"),
    ("CombwatchMappingQueueDeep", "mapping_queue", "mapping", 1, "warning", 7,
     "r1 side A: 7 mapping jobs queued"),
]


# Alerts on a series other than the rule verdicts: name, series, values over
# minutes 0..19, (minute, firing?) checks, labels and summary when firing.
OTHER = [
    ("CombwatchGpioDown", 'combwatch_driver_up{robot="r1",side="A",driver="gpio",instance="127.0.0.1:9464",job="combwatch"}',
     "1x4 0x9 1x5", [(3, False), (5, False), (8, True), (16, False)],  # for: 1m
     "{severity: critical, robot: r1, side: A, driver: gpio, instance: \"127.0.0.1:9464\", job: combwatch}",
     "r1 side A: the GPIO lines cannot be opened"),
]


# The last scan's id, as combwatch_scan_info carries it (a robot name with a
# space, as [labels] allows), and the report URL that the alerts on a scan's
# figures must then carry: the id path-encoded.
SCAN_ID = "hive r1-A-20261218T101500Z-3"
REPORT = "http://127.0.0.1:9464/scans/hive%20r1-A-20261218T101500Z-3/"


def with_report():
    """names of the alerts whose annotations carry `report`."""
    out, name = set(), None
    with open(RULES) as f:
        for line in f:
            m = re.match(r"\s*- alert: (\w+)", line)
            if m:
                name = m.group(1)
            if re.match(r"\s*report: ", line) and name:
                out.add(name)
    return out


def descriptions():
    """alert name -> its description template, read from the rules file."""
    out, name = {}, None
    with open(RULES) as f:
        for line in f:
            m = re.match(r"\s*- alert: (\w+)", line)
            if m:
                name = m.group(1)
            m = re.match(r'\s*description: "(.*)"\s*$', line)
            if m and name:
                out[name] = m.group(1)
    return out


def main():
    names = sorted({a[0] for a in ALERTS} | {o[0] for o in OTHER})
    described = descriptions()
    reporting = with_report()
    missing = set(described) - set(names)
    if missing:
        raise SystemExit(f"alerts without a test: {sorted(missing)}")
    out = [
        "# promtool test rules: each alert of diagnostics/alerts/combwatch.rules.yml",
        "# fires while the daemon rates its rule at the alert's severity, and only",
        "# then; OK (0), the other level and STALE (3) stay silent, and while it",
        "# fires no other alert does. Written by tests/metrics/make_rules_test.py:",
        "# edit that and run it again.",
        "rule_files:",
        "  - ../../diagnostics/alerts/combwatch.rules.yml",
        "evaluation_interval: 1m",
        "tests:",
    ]
    for alert, rule, comp, status, sev, value, summary in ALERTS:
        other = {1: 2, 2: 1}[status]
        labels = (f'robot="r1",side="A",component="{comp}",rule="{rule}",'
                  f'instance="127.0.0.1:9464",job="combwatch"')
        # minutes 0-4 OK, 5-9 this level, 10-14 the other level, 15-19 STALE
        out += [
            f"  - name: {alert} on {rule} status {status}",
            "    interval: 1m",
            "    input_series:",
            f"      - series: 'combwatch_health_rule_status{{{labels}}}'",
            f"        values: '0x4 {status}x4 {other}x4 3x4'",
            f"      - series: 'combwatch_health_rule_value{{{labels}}}'",
            f"        values: '0x4 {value}x4 {value}x4 {value}x4'",
            "      - series: 'combwatch_scan_info{robot=\"r1\",side=\"A\",scan_id=\"" + SCAN_ID +
            "\",instance=\"127.0.0.1:9464\",job=\"combwatch\"}'",
            "        values: '1x19'",
            "    alert_rule_test:",
        ]
        for minute in (2, 7, 12, 17):
            out += [f"      - eval_time: {minute}m", f"        alertname: {alert}"]
            if minute == 7:
                out += [
                    "        exp_alerts:",
                    f"          - exp_labels: {{severity: {sev}, robot: r1, side: A, component: {comp}, "
                    f'rule: {rule}, instance: "127.0.0.1:9464", job: combwatch}}',
                    "            exp_annotations:",
                    f'              summary: "{summary}"',
                ]
                if alert in described:
                    d = described[alert].replace("{{ $labels.rule }}", rule)
                    out.append(f'              description: "{d}"')
                if alert in reporting:
                    out.append(f'              report: "{REPORT}"')
            else:
                out.append("        exp_alerts: []")
        for other_alert in names:
            if other_alert != alert:
                out += ["      - eval_time: 7m", f"        alertname: {other_alert}", "        exp_alerts: []"]
    for alert, series, values, checks, labels, summary in OTHER:
        out += [
            f"  - name: {alert}",
            "    interval: 1m",
            "    input_series:",
            f"      - series: '{series}'",
            f"        values: '{values}'",
            "    alert_rule_test:",
        ]
        for minute, firing in checks:
            out += [f"      - eval_time: {minute}m", f"        alertname: {alert}"]
            if firing:
                out += ["        exp_alerts:", f"          - exp_labels: {labels}", "            exp_annotations:",
                        f'              summary: "{summary}"',
                        f'              description: "{described[alert]}"']
            else:
                out.append("        exp_alerts: []")
    path = os.path.join(HERE, "combwatch.rules.test.yml")
    text = "\n".join(out) + "\n"
    if "--check" in sys.argv:
        with open(path) as f:
            if f.read() != text:
                raise SystemExit(f"{path} is out of date: run python3 {__file__}")
        return
    with open(path, "w") as f:
        f.write(text)


if __name__ == "__main__":
    main()
