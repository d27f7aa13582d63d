// Shared pieces of the `combwatch` subcommands: exit codes, error output, the
// progress bar and the registry that main() runs. Each subcommand lives in its
// own cmd_*.cc and registers itself through one Add*Command function.
#pragma once

#include <cstddef>
#include <filesystem>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include <CLI/CLI.hpp>

#include "core/result.h"
#include "core/scan/scan.h"
#include "daemon/process/web_library.h"

namespace combwatch::cli {

inline constexpr int kExitFailed = 1;
inline constexpr int kExitUsage = 2;
inline constexpr int kExitInputDefects = 3;
// register3d: done, the files are written, but the result is not trustworthy
// (the same status as kExitInputDefects: "done, but look at what was said").
inline constexpr int kExitUnreliable = 3;
// --backend slurm: sbatch or squeue failed (controller unreachable, ...): nothing
// was lost, submitting again later is safe (the daemon retries on this status).
inline constexpr int kExitSubmitFailed = 4;

// Prints "combwatch: <message>" to stderr and returns kExitFailed.
int Fail(const std::string& message);

// Each issue once, "combwatch: file:line: message", to stderr.
void PrintIssues(const std::vector<ScanIssue>& issues);

int HardwareThreads();

// The OpenSeadragon build the map page copies: $COMBWATCH_WEB_DIR/openseadragon,
// else web/openseadragon beside the binary (build tree), else
// ../share/combwatch/web/openseadragon (installed). An error lists where it looked.
Result<std::filesystem::path> FindViewerDir();  // OpenSeadragon

// Writes through a temporary file and a rename: readers never see half a file.
Status WriteText(const std::filesystem::path& path, const std::string& text);

// A one-line progress bar on a terminal; silent otherwise (logs, CI).
class ProgressBar {
 public:
  ProgressBar(std::string label, bool quiet);
  ~ProgressBar();
  ProgressBar(const ProgressBar&) = delete;
  ProgressBar& operator=(const ProgressBar&) = delete;
  void operator()(size_t done, size_t total);

 private:
  std::string label_;
  bool enabled_;
  bool drawn_ = false;
  int last_ = -1;
};

// A registered subcommand: main() runs `run` when `app` was parsed.
struct Subcommand {
  CLI::App* app = nullptr;
  std::function<int()> run;
};
using Subcommands = std::vector<Subcommand>;

// Registers a subcommand whose options live in an Args value kept alive by
// the returned run function. `bind` adds the options; `run` does the work.
template <typename Args>
void Register(CLI::App& parent, Subcommands& out, const std::string& name, const std::string& description,
              const std::function<void(CLI::App&, Args&)>& bind, std::function<int(const Args&)> run) {
  auto args = std::make_shared<Args>();
  CLI::App* sub = parent.add_subcommand(name, description);
  bind(*sub, *args);
  out.push_back({sub, [args, run = std::move(run)] { return run(*args); }});
}

// One per cmd_*.cc.
void AddSimCommand(CLI::App& app, Subcommands& out);
void AddDiagnoseCommand(CLI::App& app, Subcommands& out);
void AddEvaluateCommand(CLI::App& app, Subcommands& out);
void AddBenchCommands(CLI::App& app, Subcommands& out);
void AddHistoryCommand(CLI::App& app, Subcommands& out);
void AddReportCommand(CLI::App& app, Subcommands& out);
void AddMapCommand(CLI::App& app, Subcommands& out);   // also map-chunk, map-merge
void AddJobsCommand(CLI::App& app, Subcommands& out);  // in cmd_map.cc
void AddMosaicCommands(CLI::App& app, Subcommands& out);
void AddServeCommand(CLI::App& app, Subcommands& out);
void AddRegister3dCommand(CLI::App& app, Subcommands& out);

}  // namespace combwatch::cli
