#include "daemon/lifecycle/slurm_mapping_worker.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>

#include "core/clock.h"

namespace fs = std::filesystem;

namespace combwatch::daemon {

namespace {

constexpr int kExitSubmitFailed = 4;  // combwatch map --backend slurm: sbatch/squeue failed (daemon/cli/cli_common.h)
constexpr int kExitInputDefects = 3;


// The reason on the last line of the CLI's stderr ("combwatch: ...").
std::string LastLine(const std::string& text) {
  std::string t = text;
  while (!t.empty() && (t.back() == '\n' || t.back() == ' ')) t.pop_back();
  const size_t nl = t.rfind('\n');
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

}  // namespace

SlurmMappingWorker::SlurmMappingWorker(SlurmMappingWorkerOptions options, HistoryDb& history, std::mutex& history_mutex,
                                       Logger& log, MappingFinished on_finished)
    : MappingQueueWorker(history, history_mutex, log, std::move(on_finished)), options_(std::move(options)) {
  if (options_.command.empty()) options_.command = DefaultMappingCommand();
}

SlurmMappingWorker::~SlurmMappingWorker() { Stop(); }

std::vector<std::string> SlurmMappingWorker::CommandLine(const std::string& scan_dir, const std::string& out_dir) const {
  std::vector<std::string> argv = {options_.command, "map", scan_dir, "--out", out_dir, "--backend", "slurm",
                                   "--chunk", std::to_string(options_.chunk), "--cpus-per-task",
                                   std::to_string(options_.cpus_per_task), "-q"};
  if (!options_.partition.empty()) {
    argv.push_back("--partition");
    argv.push_back(options_.partition);
  }
  for (const auto& a : options_.sbatch_args) argv.push_back("--sbatch-arg=" + a);
  for (const auto& a : options_.extra_args) argv.push_back(a);
  return argv;
}

void SlurmMappingWorker::Loop() {
  while (!Stopping()) {
    // Submit every job that may be claimed now (deferred ones wait for their time).
    while (const std::optional<MappingJob> job = ClaimNext()) {
      SubmitClaimed(*job);
      if (Stopping()) return;
    }
    PollRunning();
    RefreshQueueDepth();
    if (!WaitForWork(std::chrono::duration<double>(options_.poll_seconds))) return;
  }
}

void SlurmMappingWorker::Finish(const MappingJob& job, bool ok, const std::string& error) {
  const BusyScope busy(*this);  // the outcome, then the fused map
  last_state_.erase(job.id);
  RecordOutcome(job, ok, error);
  if (ok && !Stopping()) UpdateFusedMap(job, options_.command, options_.fused, options_.priority);
}

void SlurmMappingWorker::SubmitClaimed(const MappingJob& job) {
  std::string scan_dir;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto rec = history_.FindScan(job.scan_id);
    if (rec.ok() && *rec) scan_dir = (*rec)->spool_dir;
  }
  if (scan_dir.empty()) {
    Finish(job, false, "the recorded scan is not in the history or was removed before it could be mapped");
    return;
  }
  std::error_code ec;
  if (fs::is_directory(job.output_dir, ec)) {
    // Committed by a merge job while the daemon was away.
    log_.Info("mapping", "map of a previous run found complete in " + job.output_dir, job.scan_id);
    Finish(job, true, "");
    return;
  }
  const std::vector<std::string> argv = CommandLine(scan_dir, job.output_dir);
  log_.Info("mapping", "submitting " + argv[0] + " map " + scan_dir + " --backend slurm", job.scan_id);
  auto run = slurm::RunProcess(argv, std::chrono::minutes(10));
  const int status = run.ok() ? run->status : -1;
  const std::string why = run.ok() ? LastLine(run->err) : run.error().message;
  if (status == kExitSubmitFailed) {
    const int failures = job.submit_failures + 1;
    const double wait_s = options_.submit_retry_seconds * std::pow(2.0, std::min(failures - 1, 5));
    {
      std::lock_guard<std::mutex> lock(history_mutex_);
      if (Status st = history_.DeferJob(job.id, why, RealtimeNowNs() + int64_t(wait_s * 1e9)); !st)
        log_.Error("mapping", "cannot defer the job: " + st.error().message, job.scan_id);
    }
    log_.Warn("mapping",
              "cannot submit to Slurm (" + why + "); the scan stays queued, retry in " + std::to_string(int(wait_s)) +
                  " s (failure " + std::to_string(failures) + ")",
              job.scan_id);
    return;
  }
  if (status != 0 && status != kExitInputDefects) {
    Finish(job, false, status < 0 ? why : "combwatch map --backend slurm exited with status " + std::to_string(status) + ": " + why);
    return;
  }
  // Submitted (or found still queued): record the job ids of the spool's last submission.
  auto spool = slurm::ReadSpool(slurm::PartialDir(job.output_dir));
  if (!spool.ok()) {
    if (fs::is_directory(job.output_dir, ec)) Finish(job, true, "");  // already committed
    else Finish(job, false, spool.error().message);
    return;
  }
  if (spool->submissions.empty()) {
    Finish(job, false, "the Slurm spool has no submission");
    return;
  }
  const slurm::Submission& last = spool->submissions.back();
  std::lock_guard<std::mutex> lock(history_mutex_);
  auto known = history_.SubmissionsOf(job.id);
  const bool recorded = known.ok() && std::any_of(known->begin(), known->end(), [&](const JobSubmission& s) {
                          return s.merge_id == last.merge_id && s.array_id == last.array_id;
                        });
  if (!recorded) {
    JobSubmission s{last.submitted_ns, last.array_id, last.merge_id, int64_t(last.chunks.size())};
    if (Status st = history_.RecordSubmission(job.id, s); !st)
      log_.Error("mapping", "cannot record the submission: " + st.error().message, job.scan_id);
    log_.Info("mapping",
              "submitted to Slurm: array " + (last.array_id.empty() ? "-" : last.array_id) + " (" +
                  std::to_string(last.chunks.size()) + " of " + std::to_string(spool->chunks) + " chunks), merge " +
                  last.merge_id,
              job.scan_id);
  } else {
    log_.Info("mapping", "still queued in Slurm: merge " + last.merge_id, job.scan_id);
  }
}

void SlurmMappingWorker::PollRunning() {
  std::vector<MappingJob> running;
  {
    std::lock_guard<std::mutex> lock(history_mutex_);
    auto jobs = history_.Jobs();
    if (!jobs.ok()) {
      log_.Error("mapping", "cannot list the jobs: " + jobs.error().message);
      return;
    }
    for (const auto& j : *jobs)
      if (j.state == JobState::kRunning) running.push_back(j);
  }
  for (const MappingJob& job : running) {
    auto state = slurm::QueryMapState(job.output_dir, options_.queries);
    if (!state.ok()) {
      std::error_code ec;
      if (fs::is_directory(job.output_dir, ec)) {  // committed without a spool we can read: still a map
        Finish(job, true, "");
        continue;
      }
      if (slurm::IsSubmitFailure(state.error())) {
        // The controller is away: the jobs run on (or not); look again next time.
        if (!poll_error_logged_) log_.Warn("mapping", "cannot ask Slurm: " + state.error().message, job.scan_id);
        poll_error_logged_ = true;
        continue;
      }
      Finish(job, false, state.error().message);
      continue;
    }
    poll_error_logged_ = false;
    const std::string summary = state->Summary();
    if (state->overall == slurm::TaskState::kDone) {
      Finish(job, true, "");
      std::lock_guard<std::mutex> lock(history_mutex_);
      (void)history_.SetExternalState(job.id, summary);
      continue;
    }
    if (state->overall == slurm::TaskState::kFailed) {
      {
        std::lock_guard<std::mutex> lock(history_mutex_);
        (void)history_.SetExternalState(job.id, summary);
      }
      Finish(job, false, "Slurm: " + summary + " (logs in " + (slurm::SpoolDir(state->work_dir) / "logs").string() + ")");
      continue;
    }
    if (last_state_[job.id] != summary) {
      last_state_[job.id] = summary;
      log_.Debug("mapping", "Slurm: " + summary, job.scan_id);
      std::lock_guard<std::mutex> lock(history_mutex_);
      (void)history_.SetExternalState(job.id, summary);
    }
  }
}

}  // namespace combwatch::daemon
