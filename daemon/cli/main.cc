// combwatch: the command line over the libraries. Subcommands stay thin: the
// work is in core/, sim/, diagnostics/ and bench/, shared with the daemon.
// Each subcommand is one cmd_*.cc registered below.
//
// Exit status: 0 done; 1 failed (the one-line error says why); 2 bad usage;
// 3 done, but the input had defects that were reported and left out;
// 4 (map --backend slurm) Slurm refused or could not be reached: try again later.
#include <cstdio>

#include "combwatch/version.h"
#include "daemon/cli/cli_common.h"
#include "daemon/process/memory.h"

using namespace combwatch;
using namespace combwatch::cli;

int main(int argc, char** argv) {
  KeepLargeAllocations();
  CLI::App app{"combwatch: hardware diagnostics and comb mapping for robotic observation hives"};
  app.require_subcommand(1);
  app.set_version_flag("--version", std::string("combwatch ") + kVersion);

  Subcommands commands;
  AddSimCommand(app, commands);
  AddDiagnoseCommand(app, commands);
  AddEvaluateCommand(app, commands);
  AddBenchCommands(app, commands);
  AddHistoryCommand(app, commands);
  AddReportCommand(app, commands);
  AddMapCommand(app, commands);
  AddJobsCommand(app, commands);
  AddMosaicCommands(app, commands);
  AddServeCommand(app, commands);
  AddRegister3dCommand(app, commands);

  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "combwatch: %s (see --help)\n", e.what());
    return kExitUsage;
  }
  for (const auto& command : commands) {
    if (command.app->parsed()) return command.run();
  }
  return kExitUsage;
}
