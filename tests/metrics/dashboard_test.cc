// The Grafana dashboard and the alert rules reference only metrics the
// exporter defines, and the dashboard has what the issue asks for.
#include <gtest/gtest.h>

#include <fstream>
#include <optional>
#include <regex>
#include <set>

#include <nlohmann/json.hpp>

#include "diagnostics/health/health.h"
#include "diagnostics/metrics/metrics.h"

namespace combwatch {
namespace {

const std::string kSource = COMBWATCH_SOURCE_DIR;

std::string ReadAll(const std::string& path) {
  std::ifstream in(path);
  return std::string((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
}

// combwatch_* names in a PromQL text, histogram series folded onto their family.
std::set<std::string> MetricsIn(const std::string& text) {
  std::set<std::string> out;
  static const std::regex name(R"(combwatch_[a-z0-9_]+)");
  for (auto it = std::sregex_iterator(text.begin(), text.end(), name); it != std::sregex_iterator(); ++it) {
    std::string n = it->str();
    for (const std::string suffix : {"_bucket", "_sum", "_count"}) {
      if (n.size() > suffix.size() && n.compare(n.size() - suffix.size(), suffix.size(), suffix) == 0 &&
          n.rfind("combwatch_pair_registration_seconds", 0) == 0) {
        n = n.substr(0, n.size() - suffix.size());
      }
    }
    out.insert(n);
  }
  return out;
}

void CollectExprs(const nlohmann::json& j, std::vector<std::string>& out) {
  if (j.is_object()) {
    for (const auto& [k, v] : j.items()) {
      if ((k == "expr" || k == "definition") && v.is_string()) out.push_back(v.get<std::string>());
      CollectExprs(v, out);
    }
  } else if (j.is_array()) {
    for (const auto& v : j) CollectExprs(v, out);
  }
}

TEST(Dashboard, ParsesAndUsesOnlyExportedMetrics) {
  const std::string text = ReadAll(kSource + "/diagnostics/dashboards/combwatch.json");
  ASSERT_FALSE(text.empty());
  const nlohmann::json dash = nlohmann::json::parse(text, nullptr, false);
  ASSERT_FALSE(dash.is_discarded()) << "combwatch.json does not parse";
  std::vector<std::string> exprs;
  CollectExprs(dash, exprs);
  ASSERT_GT(exprs.size(), 10u);
  const auto names = MetricsExporter::MetricNames();
  const std::set<std::string> known(names.begin(), names.end());
  std::set<std::string> used;
  for (const std::string& e : exprs) {
    for (const std::string& m : MetricsIn(e)) {
      EXPECT_TRUE(known.count(m)) << m << " in " << e;
      used.insert(m);
    }
  }
  // What the dashboard must show: drift, correction, affine deviation and its parts, success per kind.
  for (const char* m : {"combwatch_scan_drift_pixels_per_step", "combwatch_scan_odometry_correction_pixels",
                        "combwatch_scan_affine_deviation", "combwatch_scan_rotation_radians",
                        "combwatch_scan_scale_deviation", "combwatch_scan_shear",
                        "combwatch_scan_registration_success_ratio"}) {
    EXPECT_TRUE(used.count(m)) << m << " not on the dashboard";
  }
  // Per robot and side through template variables, used by the per-scan panels.
  std::set<std::string> vars;
  for (const auto& v : dash["templating"]["list"]) vars.insert(v["name"].get<std::string>());
  EXPECT_TRUE(vars.count("robot") && vars.count("side") && vars.count("datasource"));
  for (const std::string& e : exprs) {
    if (e.find("combwatch_scan_drift") != std::string::npos) {
      EXPECT_NE(e.find("robot=~\"$robot\""), std::string::npos) << e;
      EXPECT_NE(e.find("side=~\"$side\""), std::string::npos) << e;
    }
  }
  std::set<int> ids;
  for (const auto& p : dash["panels"]) EXPECT_TRUE(ids.insert(p["id"].get<int>()).second) << "duplicate panel id";
}

// The rule a panel's colours stand for: the rule of the combwatch_health_rule_value
// it shows, or scan_age for the time since the last scan.
std::optional<HealthRule> PanelRule(const nlohmann::json& panel) {
  if (!panel.contains("targets")) return std::nullopt;
  for (const auto& t : panel.at("targets")) {
    const std::string e = t.value("expr", "");
    static const std::regex rule_value(R"re(combwatch_health_rule_value\{rule="([a-z_]+)")re");
    std::smatch m;
    HealthRule r;
    if (std::regex_search(e, m, rule_value) && ParseHealthRule(m[1].str(), &r)) return r;
    if (e.find("combwatch_scan_completed_timestamp_seconds") != std::string::npos) return HealthRule::kScanAge;
  }
  return std::nullopt;
}

TEST(Dashboard, ColourStepsAreTheShippedHealthLevels) {
  const nlohmann::json dash = nlohmann::json::parse(ReadAll(kSource + "/diagnostics/dashboards/combwatch.json"));
  const std::vector<RuleLevel> levels = RuleLevels(HealthThresholds{});
  std::set<HealthRule> shown;
  for (const auto& panel : dash["panels"]) {
    const nlohmann::json::json_pointer where("/fieldConfig/defaults/thresholds/steps");
    if (!panel.contains(where)) continue;
    const nlohmann::json& steps = panel.at(where);
    const std::optional<HealthRule> rule = PanelRule(panel);
    ASSERT_TRUE(rule) << panel["title"] << ": colour steps that stand for no health rule";
    std::multiset<double> in_panel, in_rule;
    for (const auto& step : steps) {
      if (!step["value"].is_null()) in_panel.insert(step["value"].get<double>());
    }
    for (const RuleLevel& l : levels) {
      if (l.rule == *rule) in_rule.insert(l.value);
    }
    EXPECT_EQ(in_panel, in_rule) << panel["title"] << " against " << HealthRuleName(*rule);
    // Worse is red: the error level's colour is red, the warning's yellow.
    for (const auto& step : steps) {
      if (step["value"].is_null()) continue;
      const double v = step["value"].get<double>();
      for (const RuleLevel& l : levels) {
        if (l.rule != *rule || l.value != v) continue;
        const bool lower_is_worse = *rule == HealthRule::kRegistrationSuccess || *rule == HealthRule::kStorageFree;
        const char* want = l.level == ComponentStatus::kError ? (lower_is_worse ? "yellow" : "red")
                                                               : (lower_is_worse ? "green" : "yellow");
        EXPECT_EQ(step["color"].get<std::string>(), want) << panel["title"] << " at " << v;
      }
    }
    shown.insert(*rule);
  }
  for (HealthRule r : {HealthRule::kOdometryDrift, HealthRule::kOdometryCorrection, HealthRule::kMountAffine,
                       HealthRule::kRegistrationSuccess, HealthRule::kScanAge}) {
    EXPECT_TRUE(shown.count(r)) << HealthRuleName(r) << " has no coloured panel";
  }
  // The verdicts themselves are on the dashboard too.
  std::vector<std::string> exprs;
  CollectExprs(dash, exprs);
  bool verdicts = false;
  for (const std::string& e : exprs) verdicts = verdicts || e.find("combwatch_health_rule_status") != std::string::npos;
  EXPECT_TRUE(verdicts);
}

TEST(AlertRules, EveryRuleLevelHasItsAlert) {
  // Each WARN a rule can give raises a warning alert and each ERROR a
  // critical one, keyed on combwatch_health_rule_status (the camera and
  // positions WARN, a reconnect in progress, on purpose alerts nothing).
  const std::string text = ReadAll(kSource + "/diagnostics/alerts/combwatch.rules.yml");
  auto alerted = [&](const std::string& rule, int status) {
    const std::regex re("combwatch_health_rule_status\\{rule=~?\"[a-z_|]*\\b" + rule + "\\b[a-z_|]*\"\\} == " +
                        std::to_string(status));
    return std::regex_search(text, re);
  };
  for (HealthRule r : kAllHealthRules) {
    const std::string name = HealthRuleName(r);
    const bool driver = r == HealthRule::kCamera || r == HealthRule::kPositions;
    const bool warns = r != HealthRule::kStorageWrite && !driver;
    const bool errors = r != HealthRule::kRegistrationDrop && r != HealthRule::kMappingJob &&
                        r != HealthRule::kMappingQueue && r != HealthRule::kScanPairs;
    if (warns) {
      EXPECT_TRUE(alerted(name, 1)) << name << " WARN raises no alert";
    }
    if (errors) {
      EXPECT_TRUE(alerted(name, 2)) << name << " ERROR raises no alert";
    }
  }
  // No number of the daemon's is repeated in the file.
  EXPECT_FALSE(std::regex_search(text, std::regex(R"(expr:.*[<>] *[0-9])"))) << "a threshold in an alert expression";
}

// Each per-scan panel links, at any point, to the report of the scan it
// showed then (/scans/?at=, ReportPages); the last-scan panel joins the info
// metric and links by scan id; both start from the `reports` variable.
TEST(Dashboard, PerScanPanelsLinkToTheScansReport) {
  const nlohmann::json dash = nlohmann::json::parse(ReadAll(kSource + "/diagnostics/dashboards/combwatch.json"));
  bool variable = false;
  for (const auto& v : dash["templating"]["list"])
    if (v["name"] == "reports") variable = v["type"] == "textbox" && !v["query"].get<std::string>().empty();
  EXPECT_TRUE(variable) << "a textbox variable `reports` with a default";
  size_t per_scan = 0, last_scan = 0;
  for (const auto& panel : dash["panels"]) {
    std::vector<std::string> exprs;
    CollectExprs(panel["targets"], exprs);
    bool scan_figure = false, joins_info = false;
    for (const std::string& e : exprs) {
      scan_figure |= e.find("combwatch_scan_") != std::string::npos ||
                     e.find("combwatch_health_rule_value") != std::string::npos;
      joins_info |= e.find("group_left(scan_id) combwatch_scan_info") != std::string::npos;
    }
    if (!scan_figure) continue;
    const nlohmann::json links = panel["fieldConfig"]["defaults"].value("links", nlohmann::json::array());
    ASSERT_EQ(links.size(), 1u) << panel["title"] << ": a per-scan panel without its report link";
    const std::string url = links[0]["url"];
    // Grafana percent-encodes variables in data links: the base URL raw.
    EXPECT_EQ(url.rfind("${reports:raw}/scans/", 0), 0u) << panel["title"] << ": " << url;
    if (joins_info) {
      EXPECT_EQ(url, "${reports:raw}/scans/${__field.labels.scan_id}/") << panel["title"];
      ++last_scan;
    } else {
      EXPECT_EQ(url, "${reports:raw}/scans/?at=${__value.time}") << panel["title"];
      ++per_scan;
    }
  }
  EXPECT_GE(per_scan, 10u);
  EXPECT_EQ(last_scan, 1u);
}

TEST(AlertRules, UseOnlyExportedMetrics) {
  const std::string text = ReadAll(kSource + "/diagnostics/alerts/combwatch.rules.yml");
  ASSERT_FALSE(text.empty());
  const auto names = MetricsExporter::MetricNames();
  const std::set<std::string> known(names.begin(), names.end());
  // Annotations mention metric families by prefix ("_scale_deviation"); only
  // full names count.
  const std::set<std::string> used = MetricsIn(text);
  ASSERT_FALSE(used.empty());
  for (const std::string& m : used) EXPECT_TRUE(known.count(m)) << m;
}

}  // namespace
}  // namespace combwatch
