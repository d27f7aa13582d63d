#include "tests/support/slurm_cluster.h"

#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <fstream>
#include <random>
#include <sstream>
#include <thread>
#include <vector>

#include "tests/support/process.h"

namespace fs = std::filesystem;

namespace combwatch::testing {

std::string FindProgram(const std::string& name) {
  std::string path = std::getenv("PATH") ? std::getenv("PATH") : "/usr/bin:/bin";
  path += ":/usr/sbin:/sbin:/usr/local/sbin";
  std::stringstream dirs(path);
  std::string d;
  while (std::getline(dirs, d, ':')) {
    const fs::path p = fs::path(d) / name;
    if (!d.empty() && access(p.c_str(), X_OK) == 0) return p.string();
  }
  return "";
}

std::optional<std::string> LocalSlurm::Missing() {
  std::string missing;
  for (const char* p : {"munged", "slurmctld", "slurmd", "sbatch", "squeue", "scontrol", "scancel", "sinfo"})
    if (FindProgram(p).empty()) missing += std::string(missing.empty() ? "" : ", ") + p;
  if (!missing.empty()) return "not installed: " + missing + " (Debian: munge slurmctld slurmd slurm-client)";
  // slurmd 22.05 initialises its cgroup plugin whatever the proctrack and
  // task plugins, and exits without a cgroup filesystem (a bare chroot or
  // container): "No filesystem mounted on /sys/fs/cgroup".
  std::error_code ec;
  const bool v2 = fs::exists("/sys/fs/cgroup/cgroup.controllers", ec);
  const bool v1 = fs::exists("/sys/fs/cgroup/cpuset", ec) || fs::exists("/sys/fs/cgroup/systemd", ec);
  if (!v1 && !v2) return "no cgroup filesystem mounted on /sys/fs/cgroup: slurmd cannot start";
  return std::nullopt;
}

LocalSlurm::~LocalSlurm() { Stop(); }

std::string LocalSlurm::Run(const std::string& command, int* status) const {
  const std::string line = "SLURM_CONF='" + conf().string() + "' " + command + " 2>&1";
  FILE* p = popen(line.c_str(), "r");
  std::string out;
  if (!p) return out;
  char buf[4096];
  size_t n;
  while ((n = fread(buf, 1, sizeof buf, p)) > 0) out.append(buf, n);
  const int rc = pclose(p);
  if (status) *status = WIFEXITED(rc) ? WEXITSTATUS(rc) : 128;
  return out;
}

std::string LocalSlurm::Logs() const {
  std::string out;
  for (const char* f : {"munged.log", "slurmctld.log", "slurmd.log", "slurmctld.out", "slurmd.out"}) {
    std::string text = ReadFile(dir_ / f);
    if (text.size() > 1500) text = "..." + text.substr(text.size() - 1500);
    if (!text.empty()) out += std::string("\n--- ") + f + "\n" + text;
  }
  return out;
}

std::string LocalSlurm::Start(int cpus) {
  if (auto missing = Missing()) return *missing;
  char tmpl[] = "/tmp/cw-slurm-XXXXXX";
  if (!mkdtemp(tmpl)) return "mkdtemp failed";
  dir_ = tmpl;
  for (const char* sub : {"state", "spool", "munge"}) fs::create_directories(dir_ / sub);
  fs::permissions(dir_ / "munge", fs::perms::owner_all);

  // The munge key: 1024 random bytes, readable by its owner only.
  {
    std::random_device rd;
    std::ofstream key(dir_ / "munge" / "munge.key", std::ios::binary);
    for (int k = 0; k < 256; ++k) {
      const uint32_t v = rd();
      key.write(reinterpret_cast<const char*>(&v), sizeof v);
    }
  }
  fs::permissions(dir_ / "munge" / "munge.key", fs::perms::owner_read | fs::perms::owner_write);
  const fs::path socket = dir_ / "munge" / "munge.socket";
  munged_ = Spawn({FindProgram("munged"), "--foreground", "--force", "--key-file=" + (dir_ / "munge/munge.key").string(),
                   "--socket=" + socket.string(), "--pid-file=" + (dir_ / "munge/munged.pid").string(),
                   "--log-file=" + (dir_ / "munged.log").string(), "--seed-file=" + (dir_ / "munge/munged.seed").string()},
                  {{}, dir_ / "munged.out", false});
  for (int k = 0; k < 100 && !fs::exists(socket); ++k) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  if (!fs::exists(socket)) return "munged did not create its socket" + Logs();

  const int ctld_port = FreeLoopbackPort();
  int d_port = FreeLoopbackPort();
  while (d_port == ctld_port) d_port = FreeLoopbackPort();
  const std::string d = dir_.string();
  {
    std::ofstream c(conf());
    c << "ClusterName=cwtest\n"
      // The address given: a bare system may lack /etc/hosts (a debootstrap
      // chroot has none), and slurmd then cannot resolve "localhost".
      << "SlurmctldHost=localhost(127.0.0.1)\n"
      << "SlurmctldPort=" << ctld_port << "\nSlurmdPort=" << d_port << "\n"
      << "AuthType=auth/munge\nCredType=cred/munge\nAuthInfo=socket=" << socket.string() << "\n"
      << "SlurmUser=root\nSlurmdUser=root\n"
      << "StateSaveLocation=" << d << "/state\nSlurmdSpoolDir=" << d << "/spool\n"
      << "SlurmctldPidFile=" << d << "/slurmctld.pid\nSlurmdPidFile=" << d << "/slurmd.pid\n"
      << "SlurmctldLogFile=" << d << "/slurmctld.log\nSlurmdLogFile=" << d << "/slurmd.log\n"
      << "ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n"
      << "SelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n"
      << "SchedulerType=sched/backfill\n"
      << "AccountingStorageType=accounting_storage/none\nJobAcctGatherType=jobacct_gather/none\n"
      << "JobCompType=jobcomp/none\nMpiDefault=none\nReturnToService=2\n"
      << "MinJobAge=300\nKillWait=2\n"
      << "NodeName=localhost NodeAddr=127.0.0.1 CPUs=" << cpus << " RealMemory=1000 State=UNKNOWN\n"
      << "PartitionName=debug Nodes=localhost Default=YES MaxTime=INFINITE State=UP\n";
  }
  const auto env = Env();
  slurmctld_ = Spawn({FindProgram("slurmctld"), "-D", "-i", "-f", conf().string()}, {env, dir_ / "slurmctld.out", false});
  slurmd_ = Spawn({FindProgram("slurmd"), "-D", "-N", "localhost", "-f", conf().string()}, {env, dir_ / "slurmd.out", false});
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(30);
  while (std::chrono::steady_clock::now() < deadline) {
    int status = 0;
    const std::string state = Run("sinfo -h -o %T", &status);
    if (status == 0 && state.rfind("idle", 0) == 0) return "";
    if (WaitExit(slurmctld_, std::chrono::milliseconds(0)) || WaitExit(slurmd_, std::chrono::milliseconds(0)))
      return "a Slurm daemon exited" + Logs();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return "the node did not reach idle within 30 s" + Logs();
}

void LocalSlurm::Stop() {
  if (slurmctld_ > 0) {
    // The jobs first: their processes are not slurmd's children.
    Run("scancel --quiet --full --user=root");
    for (int k = 0; k < 50; ++k) {
      int status = 0;
      const std::string left = Run("squeue -h -o %i", &status);
      if (status != 0 || left.empty()) break;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
  }
  for (pid_t* pid : {&slurmd_, &slurmctld_, &munged_}) {
    if (*pid <= 0) continue;
    kill(*pid, SIGTERM);
    if (!WaitExit(*pid, std::chrono::seconds(5))) {
      kill(*pid, SIGKILL);
      (void)WaitExit(*pid, std::chrono::seconds(5));
    }
    *pid = -1;
  }
  if (!dir_.empty() && !std::getenv("COMBWATCH_KEEP_TEST_DIRS")) {
    std::error_code ec;
    fs::remove_all(dir_, ec);
  }
  dir_.clear();
}

}  // namespace combwatch::testing
