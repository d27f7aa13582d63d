// combwatchd: the unattended daemon on the gantry PC (docs/daemon.md).
//
//   combwatchd [--config FILE] [--check-config] [--log-level L]
//   combwatchd --replay SCAN_DIR [SCAN_DIR...] --state-dir DIR --metrics-bind 127.0.0.1:PORT [--exit-after-replay]
//
// Exit status: 0 clean stop; 1 failed to start; 2 bad usage; 78 (EX_CONFIG) bad configuration.
#include <cstdio>
#include <filesystem>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "combwatch/version.h"
#include "daemon/config/config.h"
#include "daemon/lifecycle/daemon.h"
#include "daemon/log/logger.h"
#include "daemon/process/memory.h"
#include "daemon/process/web_library.h"

namespace fs = std::filesystem;
using namespace combwatch;
using namespace combwatch::daemon;

namespace {
}

int main(int argc, char** argv) {
  KeepLargeAllocationsBounded();
  CLI::App app{"combwatchd: records gantry scans, measures the hardware after each scan, exports it for Prometheus"};
  app.set_version_flag("--version", std::string("combwatchd ") + kVersion);
  std::string config_path, log_level, state_dir, metrics_bind, replay_faults;
  std::vector<std::string> replay;
  double replay_speed = -1, final_scrape = 3.0;
  bool check_config = false, exit_after_replay = false, wait_mapping = false, no_mapping = false;
  app.add_option("--config", config_path,
                 std::string("Configuration file (TOML); default ") + kDefaultConfigPath + " when it exists");
  app.add_flag("--check-config", check_config, "Validate the configuration, print the problems and exit (0 or 78)");
  app.add_option("--log-level", log_level, "error | warn | info | debug (overrides daemon.log_level)");
  app.add_option("--state-dir", state_dir, "Spool, history and map outputs (overrides daemon.state_dir)");
  app.add_option("--metrics-bind", metrics_bind, "HOST:PORT of the Prometheus endpoint (overrides metrics.bind)");
  app.add_option("--replay", replay,
                 "Replay recorded scan directories (one scan each) through the full daemon instead of hardware");
  app.add_option("--replay-speed", replay_speed, "0 = as fast as possible (default), 1 = recorded pace, 2 = twice as fast");
  app.add_flag("--exit-after-replay", exit_after_replay,
               "With --replay: exit 0 once every scan is diagnosed and its metrics are exported, after one last "
               "scrape window of --final-scrape-seconds (default 3 s) so a scraper sees the final values");
  app.add_option("--final-scrape-seconds", final_scrape, "The last scrape window of --exit-after-replay")
      ->check(CLI::Range(0.0, 3600.0));
  app.add_flag("--wait-for-mapping", wait_mapping, "With --exit-after-replay: also wait until the mapping queue is empty");
  app.add_option("--replay-faults", replay_faults,
                 "Fault injection for reliability tests: a JSON file of replay faults (docs/daemon.md)");
  int replay_gap_ms = 0;
  app.add_option("--replay-gap-ms", replay_gap_ms, "With --replay: idle milliseconds between scans (default 0)")
      ->check(CLI::Range(0, 3600000));
  app.add_flag("--no-mapping", no_mapping, "Do not queue mapping jobs (mapping.backend = \"none\")");
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "combwatchd: %s (see --help)\n", e.what());
    return 2;
  }

  // Configuration: the file (explicit, or the default path when present), else defaults.
  std::error_code ec;
  if (config_path.empty() && fs::exists(kDefaultConfigPath, ec)) config_path = kDefaultConfigPath;
  DaemonConfig loaded;
  if (!config_path.empty()) {
    std::vector<std::string> problems;
    auto c = LoadDaemonConfig(config_path, &problems);
    if (!c.ok()) {
      if (problems.empty()) problems.push_back(c.error().message);
      for (const auto& p : problems) std::fprintf(stderr, "combwatchd: %s\n", p.c_str());
      return kExitConfig;
    }
    loaded = *c;
  }
  DaemonConfig config = loaded;
  if (!log_level.empty() && !ParseLogLevel(log_level, &config.daemon.log_level)) {
    std::fprintf(stderr, "combwatchd: --log-level must be error, warn, info or debug\n");
    return 2;
  }
  if (!state_dir.empty()) config.daemon.state_dir = state_dir;
  if (!metrics_bind.empty()) config.metrics.bind = metrics_bind;
  if (!replay.empty()) {
    config.camera.driver = CameraDriver::kReplay;
    config.positions.driver = PositionDriver::kReplay;
    config.replay.scans = replay;
  }
  if (replay_speed >= 0) config.replay.speed = replay_speed;
  if (no_mapping) config.mapping.backend = MappingBackend::kNone;
  std::string why;
  if (!config.IsValid(&why)) {
    std::fprintf(stderr, "combwatchd: %s: %s\n", config_path.empty() ? "configuration" : config_path.c_str(), why.c_str());
    return kExitConfig;
  }
  if (check_config) {
    std::printf("%s: configuration is valid\n", config_path.empty() ? "(defaults)" : config_path.c_str());
    return 0;
  }
  if (exit_after_replay && config.positions.driver != PositionDriver::kReplay) {
    std::fprintf(stderr, "combwatchd: --exit-after-replay needs --replay (or replay drivers in the configuration)\n");
    return 2;
  }

  LoggerOptions lo;
  lo.level = config.daemon.log_level;
  Logger log(lo);
  DaemonOptions options;
  options.config = config;
  options.config_as_loaded = loaded;
  options.config_path = config_path;
  options.exit_after_replay = exit_after_replay;
  options.final_scrape_seconds = final_scrape;
  options.wait_for_mapping = wait_mapping;
  options.replay_gap_ms = replay_gap_ms;
  options.version = kVersion;
  if (auto plots = FindWebLibrary("uplot", "uPlot.iife.min.js"); plots.ok()) {
    options.report_plots_dir = *plots;
  } else {
    log.Warn("daemon", "no scan reports: " + plots.error().message);
  }
  if (!replay_faults.empty()) {
    auto faults = drivers::LoadReplayFaults(replay_faults);
    if (!faults.ok()) {
      std::fprintf(stderr, "combwatchd: %s\n", faults.error().message.c_str());
      return 2;
    }
    options.replay_faults = *faults;
  }
  return RunDaemon(options, log);
}
