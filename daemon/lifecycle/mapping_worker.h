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
#include <condition_variable>
#include <functional>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "daemon/log/logger.h"
#include "diagnostics/history/history.h"

namespace combwatch::daemon {

// What the daemon needs of a mapping backend's worker: this file's local
// worker, or SlurmMappingWorker (slurm_mapping_worker.h).
class MappingQueueWorker {
 public:
  virtual ~MappingQueueWorker() = default;
  virtual void Start() = 0;
  virtual void Stop() = 0;
  virtual void Wake() = 0;                  // a job was queued
  virtual size_t QueueDepth() const = 0;    // pending + running, as of the last look
  virtual bool LastFailed(std::string* error) const = 0;
};

// The `combwatch` next to this executable, else "combwatch" (PATH).
std::string DefaultMappingCommand();

struct MappingWorkerOptions {
  std::string command;                  // the combwatch binary; empty = next to this executable
  std::vector<std::string> extra_args;  // appended after the defaults
  int nice = 19;
  double stop_grace_seconds = 5;
};

class MappingWorker : public MappingQueueWorker {
 public:
  // `history` and `history_mutex` outlive the worker; `on_finished(ok)` is
  // called after each job (metrics).
  MappingWorker(MappingWorkerOptions options, HistoryDb& history, std::mutex& history_mutex, Logger& log,
                std::function<void(bool ok)> on_finished);
  ~MappingWorker() override;
  MappingWorker(const MappingWorker&) = delete;
  MappingWorker& operator=(const MappingWorker&) = delete;

  void Start() override;
  void Stop() override;
  void Wake() override;
  size_t QueueDepth() const override;
  bool LastFailed(std::string* error) const override;

  // The argument vector of one job (exposed for tests).
  std::vector<std::string> CommandLine(const std::string& scan_dir, const std::string& out_dir) const;

 private:
  void Loop();
  bool RunJob(const MappingJob& job, std::string* error);

  MappingWorkerOptions options_;
  HistoryDb& history_;
  std::mutex& history_mutex_;
  Logger& log_;
  std::function<void(bool)> on_finished_;
  std::thread thread_;
  mutable std::mutex mutex_;
  std::condition_variable cv_;
  bool stop_ = false, woken_ = false;
  std::atomic<size_t> depth_{0};
  bool last_failed_ = false;
  std::string last_error_;
  bool found_previous_ = false;  // the job's map was committed by an earlier run
};

}  // namespace combwatch::daemon
