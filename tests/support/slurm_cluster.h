// A real single-node Slurm cluster on localhost for one test: munged with a
// generated key, slurmctld and slurmd with a generated slurm.conf, all in a
// fresh folder under /tmp (short paths: the munge socket's sun_path), on
// free loopback ports, no accounting, proctrack/linuxproc, task/none,
// select/cons_tres with CPUs as the only consumable (so tasks pack per CPU).
//
// Start() returns once the node is idle (about 2 s). The destructor cancels
// the cluster's jobs and stops the three daemons it started, by pid
// (SIGTERM, then SIGKILL), also when the test failed. Env() is what a
// client (sbatch, squeue, combwatch) needs: SLURM_CONF.
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <map>
#include <optional>
#include <string>

namespace combwatch::testing {

class LocalSlurm {
 public:
  // nullopt when munged, slurmctld, slurmd and the clients are installed and
  // a cgroup filesystem is mounted (slurmd needs one); else what is missing.
  static std::optional<std::string> Missing();

  LocalSlurm() = default;
  ~LocalSlurm();
  LocalSlurm(const LocalSlurm&) = delete;
  LocalSlurm& operator=(const LocalSlurm&) = delete;

  // cpus: the node's CPUs (at most this machine's). Empty string on success,
  // else what failed (with the daemons' log tails).
  std::string Start(int cpus);
  void Stop();

  const std::filesystem::path& dir() const { return dir_; }
  std::filesystem::path conf() const { return dir_ / "slurm.conf"; }
  std::map<std::string, std::string> Env() const { return {{"SLURM_CONF", conf().string()}}; }
  // Runs a client command line (sh -c) with SLURM_CONF set; its stdout.
  std::string Run(const std::string& command, int* status = nullptr) const;

 private:
  std::string Logs() const;

  std::filesystem::path dir_;
  pid_t munged_ = -1, slurmctld_ = -1, slurmd_ = -1;
};

// The absolute path of a program on PATH or in /usr/sbin, /sbin; "" if none.
std::string FindProgram(const std::string& name);

}  // namespace combwatch::testing
