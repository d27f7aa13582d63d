#include "daemon/lifecycle/mapping_worker.h"

#include <fcntl.h>
#include <sched.h>
#include <signal.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cctype>
#include <chrono>
#include <cstring>
#include <filesystem>

#include "core/clock.h"

namespace fs = std::filesystem;

namespace combwatch::daemon {

std::string DefaultMappingCommand() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    const fs::path sibling = self.parent_path() / "combwatch";
    if (fs::exists(sibling, ec)) return sibling.string();
  }
  return "combwatch";  // from PATH
}

MappingQueueWorker::MappingQueueWorker(HistoryDb& history, std::mutex& history_mutex, Logger& log,
                                       MappingFinished on_finished)
    : history_(history), history_mutex_(history_mutex), log_(log), on_finished_(std::move(on_finished)) {}

void MappingQueueWorker::Start() {
  thread_ = std::thread([this] { Loop(); });
}

void MappingQueueWorker::Stop() {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (stop_ && !thread_.joinable()) return;
    stop_ = true;
  }
  cv_.notify_all();
  if (thread_.joinable()) thread_.join();
}

void MappingQueueWorker::Wake() {
  std::lock_guard<std::mutex> lock(mutex_);
  woken_ = true;
  cv_.notify_all();
}

size_t MappingQueueWorker::QueueDepth() const { return depth_; }

bool MappingQueueWorker::LastFailed(std::string* error) const {
  std::lock_guard<std::mutex> lock(mutex_);
  if (error) *error = last_error_;
  return last_failed_;
}

bool MappingQueueWorker::Stopping() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return stop_;
}

std::optional<MappingJob> MappingQueueWorker::ClaimNext() {
  std::lock_guard<std::mutex> lock(history_mutex_);
  auto claimed = history_.ClaimNextJob(RealtimeNowNs());
  if (!claimed.ok()) {
    log_.Error("mapping", "cannot claim a job: " + claimed.error().message);
    return std::nullopt;
  }
  return *claimed;
}

void MappingQueueWorker::RefreshQueueDepth() {
  std::lock_guard<std::mutex> lock(history_mutex_);
  if (auto n = history_.PendingJobCount(); n.ok()) depth_ = size_t(*n);
}

bool MappingQueueWorker::WaitForWork(std::chrono::duration<double> timeout) {
  std::unique_lock<std::mutex> lock(mutex_);
  cv_.wait_for(lock, timeout, [&] { return stop_ || woken_; });
  woken_ = false;
  return !stop_;
}

void MappingQueueWorker::RecordOutcome(const MappingJob& job, bool ok, const std::string& error, bool log_success) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    last_failed_ = !ok;
    last_error_ = error;
  }
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    if (Status st = history_.FinishJob(job.id, ok, error, RealtimeNowNs()); !st)
      log_.Error("mapping", "cannot record the job's outcome: " + st.error().message, job.scan_id);
  }
  if (!ok) log_.Error("mapping", "mapping job failed: " + error, job.scan_id);
  else if (log_success) log_.Info("mapping", "map written to " + job.output_dir, job.scan_id);
  if (on_finished_) on_finished_(job, ok);
}

// Runs argv at idle priority (nice, SCHED_IDLE, idle I/O class) with its
// output in log_path, until it exits or Stop() (SIGTERM, then SIGKILL after
// the grace). True when it exited with 0 or 3 (done, with defects reported).
bool MappingQueueWorker::RunIdleChild(const std::vector<std::string>& args, const std::string& log_path,
                                      const std::string& what, const IdlePriority& priority, std::string* error) {
  std::vector<char*> argv;
  for (const auto& a : args) argv.push_back(const_cast<char*>(a.c_str()));
  argv.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) {
    *error = std::string("fork: ") + std::strerror(errno);
    return false;
  }
  if (pid == 0) {
    // Child: idle priority, output to the log, default signal handling.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    (void)setpriority(PRIO_PROCESS, 0, priority.nice);
    sched_param sp{};
    (void)sched_setscheduler(0, SCHED_IDLE, &sp);
    constexpr int kIoprioClassIdle = 3, kIoprioClassShift = 13, kIoprioWhoProcess = 1;
    (void)syscall(SYS_ioprio_set, kIoprioWhoProcess, 0, kIoprioClassIdle << kIoprioClassShift);
    const int fd = open(log_path.c_str(), O_WRONLY | O_CREAT | O_TRUNC | O_CLOEXEC, 0640);
    if (fd >= 0) {
      dup2(fd, 1);
      dup2(fd, 2);
    }
    execv(argv[0], argv.data());
    execvp(argv[0], argv.data());
    _exit(127);
  }
  int status = 0;
  std::optional<std::chrono::steady_clock::time_point> term_sent;
  for (;;) {
    const pid_t r = waitpid(pid, &status, WNOHANG);
    if (r == pid) break;
    if (r < 0 && errno != EINTR) {
      // The child's fate is unknown: never take its output for a result.
      *error = what + ": waitpid: " + std::strerror(errno);
      kill(pid, SIGKILL);
      return false;
    }
    if (Stopping()) {
      const auto now = std::chrono::steady_clock::now();
      if (!term_sent) {
        kill(pid, SIGTERM);
        term_sent = now;
      } else if (now - *term_sent > std::chrono::duration<double>(priority.stop_grace_seconds)) {
        kill(pid, SIGKILL);
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  if (WIFEXITED(status) && (WEXITSTATUS(status) == 0 || WEXITSTATUS(status) == 3)) return true;
  if (WIFEXITED(status) && WEXITSTATUS(status) == 127) *error = args[0] + ": cannot execute";
  else if (WIFEXITED(status)) *error = what + " exited with status " + std::to_string(WEXITSTATUS(status)) + " (see " + log_path + ")";
  else *error = what + " killed by signal " + std::to_string(WTERMSIG(status));
  return false;
}

std::string FusedFolderName(const std::string& robot, const std::string& side) {
  std::string name = "fused-" + (robot.empty() ? std::string("robot") : robot) + "-" + (side.empty() ? std::string("side") : side);
  for (char& c : name)
    if (!(std::isalnum(static_cast<unsigned char>(c)) || c == '-' || c == '_')) c = '_';
  return name;
}

bool MappingQueueWorker::UpdateFusedMap(const MappingJob& job, const std::string& command, const FusedMapOptions& fused,
                                        const IdlePriority& priority) {
  if (fused.fuse_last < 2 || fused.fused_root.empty()) return false;
  // The newest maps of this robot and side whose scans are still on disk, newest first.
  std::vector<std::pair<std::string, std::string>> maps;  // map folder, scan folder
  std::string robot, side;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto rec = history_.FindScan(job.scan_id);
    if (!rec.ok() || !*rec) return false;
    robot = (*rec)->robot;
    side = (*rec)->side;
    auto jobs = history_.Jobs();
    if (!jobs.ok()) {
      log_.Warn("mapping", "no fused map: the jobs are unreadable: " + jobs.error().message, job.scan_id);
      return false;
    }
    std::vector<MappingJob> done;
    for (const auto& j : *jobs)
      if (j.state == JobState::kDone || j.id == job.id) done.push_back(j);
    std::sort(done.begin(), done.end(), [&](const MappingJob& x, const MappingJob& y) {
      if ((x.id == job.id) != (y.id == job.id)) return x.id == job.id;  // this job first
      return x.finished_ns > y.finished_ns;
    });
    std::error_code ec;
    for (const auto& j : done) {
      if (int(maps.size()) >= fused.fuse_last) break;
      auto r = history_.FindScan(j.scan_id);
      if (!r.ok() || !*r || (*r)->robot != robot || (*r)->side != side || (*r)->spool_dir.empty()) continue;
      if (!fs::is_directory(j.output_dir, ec) || !fs::is_directory((*r)->spool_dir, ec)) continue;
      maps.emplace_back(j.output_dir, (*r)->spool_dir);
    }
  }
  if (maps.size() < 2) return false;
  const fs::path out = fs::path(fused.fused_root) / FusedFolderName(robot, side);
  const fs::path partial = out.string() + ".partial";
  std::error_code ec;
  fs::remove_all(partial, ec);
  fs::create_directories(partial, ec);
  if (ec) {
    log_.Error("mapping", "no fused map: " + partial.string() + ": " + ec.message(), job.scan_id);
    return false;
  }
  std::vector<std::string> args = {command, "fuse"};
  for (const auto& m : maps) args.push_back(m.first);
  for (const auto& m : maps) args.insert(args.end(), {"--scan", m.second});
  args.insert(args.end(), {"--out", partial.string(), "--threads", "1", "-q"});
  std::string error;
  if (!RunIdleChild(args, (partial / "fuse.log").string(), "combwatch fuse", priority, &error)) {
    if (!Stopping()) log_.Error("mapping", "fused map not updated: " + error, job.scan_id);
    return false;
  }
  // The old fused map stays in place until the new one is: moved aside, and back if the new one cannot go in.
  const fs::path old = out.string() + ".old";
  fs::remove_all(old, ec);
  const bool had_old = fs::exists(out, ec);
  if (had_old) {
    fs::rename(out, old, ec);
    if (ec) {
      log_.Error("mapping", "fused map not updated: cannot move " + out.string() + " aside: " + ec.message(),
                 job.scan_id);
      return false;
    }
  }
  fs::rename(partial, out, ec);
  if (ec) {
    const std::string why = ec.message();
    if (had_old) fs::rename(old, out, ec);
    log_.Error("mapping", "fused map not updated: cannot rename " + partial.string() + ": " + why, job.scan_id);
    return false;
  }
  fs::remove_all(old, ec);
  log_.Info("mapping", "fused map of the last " + std::to_string(maps.size()) + " scans written to " + out.string(),
            job.scan_id);
  if (fused.on_fused) fused.on_fused(job);
  return true;
}

MappingWorker::MappingWorker(MappingWorkerOptions options, HistoryDb& history, std::mutex& history_mutex, Logger& log,
                             MappingFinished on_finished)
    : MappingQueueWorker(history, history_mutex, log, std::move(on_finished)), options_(std::move(options)) {
  if (options_.command.empty()) options_.command = DefaultMappingCommand();
}

MappingWorker::~MappingWorker() { Stop(); }

std::vector<std::string> MappingWorker::CommandLine(const std::string& scan_dir, const std::string& out_dir) const {
  std::vector<std::string> argv = {options_.command, "map", scan_dir, "--out", out_dir, "--threads", "1"};
  for (const auto& a : options_.extra_args) argv.push_back(a);
  return argv;
}

void MappingWorker::Loop() {
  for (;;) {
    RefreshQueueDepth();
    if (Stopping()) return;
    const std::optional<MappingJob> job = ClaimNext();
    if (!job) {
      WaitForWork(std::chrono::seconds(10));
      continue;
    }
    // From the claim (the history holds the job as running until its
    // outcome) to the fused map.
    const BusyScope busy(*this);
    std::string error;
    found_previous_ = false;
    const bool ok = RunJob(*job, &error);
    if (!ok && Stopping()) return;  // interrupted by Stop: left running, queued again at the next start
    RecordOutcome(*job, ok, error, /*log_success=*/!found_previous_);
    if (ok && !Stopping()) UpdateFusedMap(*job, options_.command, options_.fused, options_.priority);
  }
}

bool MappingWorker::RunJob(const MappingJob& job, std::string* error) {
  std::string scan_dir;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto rec = history_.FindScan(job.scan_id);
    if (!rec.ok() || !*rec) {
      *error = "scan " + job.scan_id + " is not in the history";
      return false;
    }
    scan_dir = (*rec)->spool_dir;
  }
  if (scan_dir.empty()) {
    *error = "the recorded scan was removed before it could be mapped";
    return false;
  }
  const fs::path out(job.output_dir);
  const fs::path partial = out.string() + ".partial";
  std::error_code ec;
  // The rename below is the job's commit: a daemon killed after it but
  // before recording the outcome left a finished map; do not run it again.
  if (fs::is_directory(out, ec)) {
    log_.Info("mapping", "map of a previous run found complete in " + out.string(), job.scan_id);
    found_previous_ = true;
    return true;
  }
  fs::remove_all(partial, ec);
  fs::create_directories(partial, ec);
  if (ec) {
    *error = partial.string() + ": " + ec.message();
    return false;
  }
  const std::vector<std::string> args = CommandLine(scan_dir, partial.string());
  const std::string log_path = (partial / "map.log").string();
  log_.Info("mapping", "running " + args[0] + " map " + scan_dir, job.scan_id);
  if (!RunIdleChild(args, log_path, "combwatch map", options_.priority, error)) return false;
  // Exit 3: mapped, but the scan had defects (reported in map.log).
  fs::remove_all(out, ec);
  fs::rename(partial, out, ec);
  if (ec) {
    *error = "cannot rename " + partial.string() + ": " + ec.message();
    return false;
  }
  return true;
}

}  // namespace combwatch::daemon
