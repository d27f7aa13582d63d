// The Slurm mapping worker (mapping.backend = "slurm"): each queued job is
// submitted with `combwatch map SCAN --out DIR --backend slurm ...` (the
// CLI's one code path: spool in DIR.partial, job array + merge job, the
// merge's rename = commit; daemon/slurm/slurm_map.h), its Slurm job ids are
// recorded in the history (mapping_job_submissions, external_id), and every
// running job is polled (the spool's files + squeue/scontrol) until DIR is
// committed (done) or the submission failed (FinishJob: back to pending
// while attempts remain, and the resubmission only runs the chunks that
// have no edge file).
//
// Submission failures (`combwatch map` exit 4: sbatch or squeue failed, the
// controller is unreachable) spend no attempt: the job goes back to pending
// with a retry time (submit_retry_seconds, doubling per consecutive failure
// up to 32x), so the scan stays queued and nothing is lost. Many jobs may be
// running on the cluster at once; QueueDepth counts pending + running.
// After a daemon restart the history puts running jobs back to pending; the
// resubmission finds their jobs still queued and adopts them.
#pragma once

#include <functional>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "daemon/lifecycle/mapping_worker.h"
#include "daemon/log/logger.h"
#include "daemon/slurm/slurm_map.h"
#include "diagnostics/history/history.h"

namespace combwatch::daemon {

struct SlurmMappingWorkerOptions {
  std::string command;                   // the combwatch binary; empty = next to this executable
  std::vector<std::string> extra_args;   // appended to `combwatch map ...` (map options)
  std::string partition;
  int chunk = 64;
  int cpus_per_task = 1;
  std::vector<std::string> sbatch_args;
  double poll_seconds = 10;
  double submit_retry_seconds = 30;
  slurm::SubmitOptions queries;          // the squeue/scontrol programs used for polling
  // The rolling fused map, fused here (not on the cluster) at idle priority
  // after a map is committed; the poll loop waits for it.
  FusedMapOptions fused;
  IdlePriority priority;
};

class SlurmMappingWorker : public MappingQueueWorker {
 public:
  SlurmMappingWorker(SlurmMappingWorkerOptions options, HistoryDb& history, std::mutex& history_mutex, Logger& log,
                     MappingFinished on_finished);
  ~SlurmMappingWorker() override;

  // The submission's argument vector (exposed for tests).
  std::vector<std::string> CommandLine(const std::string& scan_dir, const std::string& out_dir) const;

 private:
  void Loop() override;
  void SubmitClaimed(const MappingJob& job);
  void PollRunning();
  void Finish(const MappingJob& job, bool ok, const std::string& error);

  SlurmMappingWorkerOptions options_;
  std::map<int64_t, std::string> last_state_;  // job id -> last polled summary (log on change)
  bool poll_error_logged_ = false;
};

}  // namespace combwatch::daemon
