// The Grafana dashboard and the alert rules reference only metrics the
// exporter defines, and the dashboard has what the issue asks for.
#include <gtest/gtest.h>

#include <fstream>
#include <regex>
#include <set>

#include <nlohmann/json.hpp>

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
