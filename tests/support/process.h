// Child processes for tests: spawn a built binary with extra environment, in
// its own process group (so a test can kill it and everything it started, as
// systemd's control group would), wait with a timeout, and free ports.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <filesystem>
#include <map>
#include <optional>
#include <string>
#include <vector>

namespace combwatch::testing {

struct SpawnOptions {
  std::map<std::string, std::string> env;  // added to (or replacing in) the test's environment
  std::filesystem::path output;            // stdout + stderr go here (empty: inherited)
  bool set_watchdog_pid = false;           // WATCHDOG_PID = the child's own pid
};

// -1 on failure.
pid_t Spawn(const std::vector<std::string>& argv, const SpawnOptions& options = {});

// The exit status (WEXITSTATUS) or 128 + signal; nullopt on timeout.
std::optional<int> WaitExit(pid_t pid, std::chrono::milliseconds timeout);

// Signals the whole process group of a Spawn()ed child.
void KillGroup(pid_t pid, int signal);

// A TCP port on 127.0.0.1 that was free a moment ago.
int FreeLoopbackPort();

std::string ReadFile(const std::filesystem::path& path);

}  // namespace combwatch::testing
