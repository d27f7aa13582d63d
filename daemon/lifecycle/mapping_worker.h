// The local mapping worker: runs each queued mapping job as
// `combwatch map SCAN --out DIR.partial --threads 1 [extra args]` in a child
// process at idle priority (nice, SCHED_IDLE, idle I/O class), one at a
// time, and renames DIR.partial to DIR when it succeeds. Job state lives in
// the history database (claimed atomically, finished with the outcome), so
// a job survives restarts: one left running by a killed daemon is queued
// again when the database is opened. Stop() terminates a running child
// (SIGTERM, then SIGKILL after a grace period) and leaves its job to be
// claimed again by the next run.
#pragma once

#include <atomic>
#include <chrono>
#include <condition_variable>
#include <functional>
#include <mutex>
#include <optional>
#include <string>
#include <thread>
#include <vector>

#include "daemon/log/logger.h"
#include "diagnostics/history/history.h"

namespace combwatch::daemon {

// Called after each job, on the worker's thread, with the history unlocked.
using MappingFinished = std::function<void(const MappingJob& job, bool ok)>;

// How the workers run a child of their own (`combwatch map`, `combwatch
// fuse`): at idle priority (nice, SCHED_IDLE, idle I/O class), terminated on
// Stop() with SIGTERM, then SIGKILL after the grace.
struct IdlePriority {
  int nice = 19;
  double stop_grace_seconds = 5;
};

// The rolling fused map (mapping.fuse_last), kept by both backends on the
// daemon's machine: after each map, `combwatch fuse` of the newest fuse_last
// maps of the scan's robot and side (scans still on disk), this one the
// reference, into fused_root/fused-ROBOT-SIDE (replaced when complete).
struct FusedMapOptions {
  int fuse_last = 0;  // 0 = off, else at least 2
  std::string fused_root;
  // Called on the worker's thread after the fused map was replaced (the
  // daemon redraws the scan's report, which then links the fused map).
  std::function<void(const MappingJob& job)> on_fused;
};

// What the daemon needs of a mapping backend's worker, and the plumbing both
// backends share: the worker thread, Stop/Wake, the queue depth and the last
// outcome. A backend implements Loop(); its destructor must call Stop()
// (Loop runs on the backend's members, which die before this base's).
class MappingQueueWorker {
 public:
  virtual ~MappingQueueWorker() = default;
  MappingQueueWorker(const MappingQueueWorker&) = delete;
  MappingQueueWorker& operator=(const MappingQueueWorker&) = delete;

  void Start();
  void Stop();
  void Wake();                  // a job was queued
  size_t QueueDepth() const;    // pending + running, as of the last look
  // A claimed job, its outcome or its fused map is being worked on now (the
  // history may already call the job done while its fused map is made).
  bool Busy() const { return busy_ > 0; }
  bool LastFailed(std::string* error) const;

 protected:
  // `history` and `history_mutex` outlive the worker; `on_finished(job, ok)`
  // is called after each job (metrics, the scan's report redrawn on its map).
  MappingQueueWorker(HistoryDb& history, std::mutex& history_mutex, Logger& log,
                     MappingFinished on_finished);

  virtual void Loop() = 0;

  // Busy() for as long as it lives.
  class BusyScope {
   public:
    explicit BusyScope(MappingQueueWorker& w) : w_(w) { ++w_.busy_; }
    ~BusyScope() { --w_.busy_; }
    BusyScope(const BusyScope&) = delete;
    BusyScope& operator=(const BusyScope&) = delete;

   private:
    MappingQueueWorker& w_;
  };

  bool Stopping() const;
  // Claims the next job that may run now; a database error is logged.
  std::optional<MappingJob> ClaimNext();
  void RefreshQueueDepth();
  // Sleeps until woken, stopped or `timeout`; false once stopping.
  bool WaitForWork(std::chrono::duration<double> timeout);
  // Records a finished job: last outcome, the history row, the log line
  // (success only when `log_success`), the metrics callback.
  void RecordOutcome(const MappingJob& job, bool ok, const std::string& error, bool log_success = true);
  // Runs args with its output in log_path until it exits or Stop(). True
  // when it exited with 0 or 3 (done, with defects reported).
  bool RunIdleChild(const std::vector<std::string>& args, const std::string& log_path, const std::string& what,
                    const IdlePriority& priority, std::string* error);
  // The fused map after `job`'s map (FusedMapOptions), with `command` as the
  // combwatch binary; on_fused is called when it was replaced. False when
  // off, when fewer than two maps qualify, or on a failure (logged).
  bool UpdateFusedMap(const MappingJob& job, const std::string& command, const FusedMapOptions& fused,
                      const IdlePriority& priority);

  HistoryDb& history_;
  std::mutex& history_mutex_;
  Logger& log_;

 private:
  MappingFinished on_finished_;
  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false, woken_ = false;
  std::atomic<size_t> depth_{0};
  std::atomic<int> busy_{0};
  bool last_failed_ = false;
  std::string last_error_;
};

// The `combwatch` next to this executable, else "combwatch" (PATH).
std::string DefaultMappingCommand();

// The rolling fused map's folder for a robot and side ("fused-ROBOT-SIDE",
// letters, digits, '-' and '_' only), under the maps folder.
std::string FusedFolderName(const std::string& robot, const std::string& side);

struct MappingWorkerOptions {
  std::string command;                  // the combwatch binary; empty = next to this executable
  std::vector<std::string> extra_args;  // appended after the defaults
  IdlePriority priority;
  FusedMapOptions fused;
};

class MappingWorker : public MappingQueueWorker {
 public:
  MappingWorker(MappingWorkerOptions options, HistoryDb& history, std::mutex& history_mutex, Logger& log,
                MappingFinished on_finished);
  ~MappingWorker() override;

  // The argument vector of one job (exposed for tests).
  std::vector<std::string> CommandLine(const std::string& scan_dir, const std::string& out_dir) const;

 private:
  void Loop() override;
  bool RunJob(const MappingJob& job, std::string* error);

  MappingWorkerOptions options_;
  bool found_previous_ = false;  // the job's map was committed by an earlier run
};

}  // namespace combwatch::daemon
