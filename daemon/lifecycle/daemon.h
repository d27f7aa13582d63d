// combwatchd: the scan lifecycle and the loops that run it.
//
// Threads (ARCHITECTURE.md): the main loop (signals, the watchdog, health,
// metrics, status; never computes), one acquisition thread (camera Grab and
// position / GPIO reads, in one order, so a frame never overtakes the
// reports that bracket it), one recorder (the current ScanSession: writes
// frames, feeds the diagnosis stream), one finisher (closes a stopped scan,
// its diagnosis, metrics, history row, health, mapping job, retention) and
// one mapping worker (`combwatch map` jobs, one at a time, idle priority).
// Queues between them are bounded; recording never waits on diagnostics.
//
// A scan starts and ends with a ScanControl event (CAN ScanControl message,
// the GPIO scan-active line, or the replay driver's one scan per directory);
// a scan without a frame for scan.inactivity_timeout_s ends as interrupted.
// SIGTERM parks the current scan (kept `.partial`, marked `interrupted`);
// at start, such scans are recorded in the history as interrupted.
#pragma once

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "combwatch/version.h"
#include "daemon/config/config.h"
#include "daemon/log/logger.h"
#include "drivers/replay/replay.h"

namespace combwatch::daemon {

struct DaemonOptions {
  DaemonConfig config;                   // as loaded, with command-line overrides applied
  DaemonConfig config_as_loaded;         // before overrides (reload compares against it)
  std::filesystem::path config_path;     // empty: no file (reload is then a no-op)
  bool exit_after_replay = false;        // replay: exit 0 once every scan is diagnosed and exported
  double final_scrape_seconds = 3.0;     // ...after this long, so a scraper sees the final values
  bool wait_for_mapping = false;         // ...and once the mapping queue is empty
  std::string version = kVersion;
  drivers::ReplayFaults replay_faults;   // fault injection for the reliability tests (--replay-faults)
  int replay_gap_ms = 0;                 // replay: idle time between scans (--replay-gap-ms; the soak samples there)
  // uPlot for the scan reports (FindWebLibrary); empty: no report is written.
  std::filesystem::path report_plots_dir;
};

// Runs until SIGTERM/SIGINT (or the end of a replay with exit_after_replay).
// Returns the process exit status: 0 clean, 1 failed to start.
int RunDaemon(const DaemonOptions& options, Logger& log);

}  // namespace combwatch::daemon
