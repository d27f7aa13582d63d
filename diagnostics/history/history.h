// HistoryDb: the daemon's SQLite history (one file, e.g. STATE/history.sqlite).
//
// What it keeps:
//   scans         a row per scan (scan_id is the key): robot, side, start/end
//                 times, outcome, frames, spool dir and size, the summary
//                 figures as columns and the whole diagnostics summary as JSON
//                 (the ScanSummary of `combwatch diagnose`, not recomputed).
//   scan_rows     the per-row figures of each scan (RowSummary).
//   mapping_jobs  the mapping job queue: at most one job per scan, state
//                 pending -> running -> done | failed (or back to pending for
//                 a retry), attempts, timestamps, backend, external job id,
//                 output dir, last error; since version 2 the retry time of
//                 a deferred submission and the backend's last state.
//   mapping_job_submissions  (version 2) every batch submission's job ids.
// Guarantees: WAL journal (the CLI reads while the daemon writes), a busy
// timeout instead of SQLITE_BUSY errors, every multi-statement change in one
// transaction, the schema versioned with PRAGMA user_version (a newer version
// than this build knows is refused; older ones are migrated on open, or
// read as they are by a read-only handle).
// ClaimNextJob takes the oldest pending job and marks it running in one
// BEGIN IMMEDIATE transaction, so two workers never get the same job. Open()
// with recover_running_jobs puts jobs a crashed daemon left `running` back to
// `pending` (their attempt stays counted): a job is never lost, and never runs twice at once; a job
// that is done is never handed out again.
// Times are Unix epoch ns (int64). Every call returns errors as values that
// name the database file and the SQLite message. Not thread safe: one
// HistoryDb per thread (open the same file twice for two threads).
#pragma once

#include <cstdint>
#include <limits>
#include <filesystem>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/result.h"
#include "diagnostics/diagnose.h"
#include "diagnostics/outcomes.h"
#include "core/enum_names.h"

struct sqlite3;

namespace combwatch {

inline constexpr int kHistorySchemaVersion = 2;  // 1: PR #4; 2: the Slurm backend (submissions, retry backoff)

struct HistoryOptions {
  int busy_timeout_ms = 5000;
  bool read_only = false;  // the CLI: never creates or migrates the file
  int max_job_attempts = 3;  // a job failing this often stays failed
  // Put jobs left `running` back to `pending` at Open. Only the process that
  // owns the queue sets this, once, at start (the daemon); a second handle in
  // the same process, or the CLI, must leave it off or it would hand out a job
  // that is still running.
  bool recover_running_jobs = false;

  bool IsValid(std::string* error) const;
};

// One scan. The summary figures are filled from a Diagnosis by RecordScan;
// has_summary is false for scans that produced none (failed, interrupted early).
struct ScanRecord {
  std::string scan_id, robot, side;
  int64_t start_ns = 0, end_ns = 0;
  ScanOutcome outcome = ScanOutcome::kComplete;
  int64_t frames = 0;
  std::string spool_dir;       // where the recorded scan lives ("" once retention removed it)
  int64_t spool_bytes = 0;     // its size on disk
  bool has_summary = false;
  ScanSummary summary;         // rows_detail is stored in scan_rows
  std::string health;          // HealthReport::Summary() at scan end, or ""
  std::string worst_health;    // "OK" / "WARN" / "ERROR" / "STALE" or ""
};

enum class JobState { kPending, kRunning, kDone, kFailed };
inline constexpr EnumName<JobState> kJobStateNames[] = {
    {JobState::kPending, "pending"}, {JobState::kRunning, "running"}, {JobState::kDone, "done"},
    {JobState::kFailed, "failed"}};
constexpr std::span<const EnumName<JobState>> EnumNames(JobState) { return kJobStateNames; }
inline const char* JobStateName(JobState v) { return NameOf(v); }

struct MappingJob {
  int64_t id = 0;
  std::string scan_id;
  JobState state = JobState::kPending;
  int attempts = 0;            // times it was claimed
  int64_t created_ns = 0, started_ns = 0, finished_ns = 0;  // 0 = not yet
  std::string backend;         // "local", or a remote backend's name
  std::string external_id;     // the backend's job id, if any
  std::string output_dir;
  std::string error;           // the last failure's message
  // Version 2:
  int64_t not_before_ns = 0;   // a deferred job is not claimed before this
  int submit_failures = 0;     // consecutive submissions that failed (controller unreachable, ...)
  std::string external_state;  // the backend's last polled state, one line
};

// One submission of a job to a batch system (the Slurm backend).
struct JobSubmission {
  int64_t submitted_ns = 0;
  std::string array_id;        // "" when no chunk needed submitting
  std::string merge_id;
  int64_t chunks = 0;          // array tasks submitted
};

struct HistoryQuery {
  int last = 0;                // 0 = all; else the newest N (by end time) of those selected
  std::string robot;           // "" = every robot
  std::string side;            // "" = every side
  int64_t from_ns = std::numeric_limits<int64_t>::min();  // end_ns in [from_ns, to_ns]
  int64_t to_ns = std::numeric_limits<int64_t>::max();
  bool complete_with_summary = false;  // only complete scans that were diagnosed
};

// What spool retention needs to decide: oldest first.
struct RetentionEntry {
  std::string scan_id;
  std::string spool_dir;
  int64_t spool_bytes = 0;
  int64_t end_ns = 0;
  bool job_pending = false;    // a job pending or running: never delete this one
};

class HistoryDb {
 public:
  static Result<std::unique_ptr<HistoryDb>> Open(const std::filesystem::path& path,
                                                 const HistoryOptions& options = {});
  ~HistoryDb();
  HistoryDb(const HistoryDb&) = delete;
  HistoryDb& operator=(const HistoryDb&) = delete;

  const std::filesystem::path& path() const { return path_; }
  int recovered_jobs() const { return recovered_jobs_; }  // running -> pending at Open

  // Inserts or replaces the scan's row, its per-row figures (from
  // diagnosis->summary.rows_detail) and the summary JSON, in one transaction.
  // With a diagnosis, record.summary / has_summary are taken from it. With
  // `job`, the scan's mapping job is queued in that same transaction (as by
  // EnqueueJob), so that a crash can never leave a recorded scan whose job
  // was lost.
  struct JobRequest {
    std::string backend, output_dir;
    int64_t now_ns = 0;
  };
  Status RecordScan(const ScanRecord& record, const Diagnosis* diagnosis = nullptr, const JobRequest* job = nullptr);
  Result<std::optional<ScanRecord>> FindScan(const std::string& scan_id);
  // Newest last, i.e. chronological (the trend table's order).
  Result<std::vector<ScanRecord>> Scans(const HistoryQuery& query = {});
  Result<std::vector<RowSummary>> RowsOf(const std::string& scan_id);
  Result<std::string> SummaryJsonOf(const std::string& scan_id);  // "" when the scan has none

  // Queues the scan's mapping job; a scan that already has one gets its id back
  // (never two jobs for a scan). Error when the scan is not recorded.
  Result<int64_t> EnqueueJob(const std::string& scan_id, const std::string& backend, const std::string& output_dir,
                             int64_t now_ns);
  // The oldest pending job, now running (attempts + 1), or nullopt.
  Result<std::optional<MappingJob>> ClaimNextJob(int64_t now_ns);
  Status SetExternalJobId(int64_t job_id, const std::string& external_id);
  // Finishes a running job. A failure goes back to pending while attempts <
  // max_job_attempts, else it stays failed. Error when the job is not running.
  Status FinishJob(int64_t job_id, bool ok, const std::string& error, int64_t now_ns);
  // A running job whose submission failed goes back to pending, claimable
  // again from not_before_ns, without spending an attempt (nothing ran).
  Status DeferJob(int64_t job_id, const std::string& error, int64_t not_before_ns);
  // Keeps a submission's job ids; external_id becomes "array A, merge M".
  Status RecordSubmission(int64_t job_id, const JobSubmission& submission);
  Result<std::vector<JobSubmission>> SubmissionsOf(int64_t job_id);  // oldest first
  Status SetExternalState(int64_t job_id, const std::string& state);
  Result<std::optional<MappingJob>> JobOf(const std::string& scan_id);
  Result<std::vector<MappingJob>> Jobs();
  Result<int64_t> PendingJobCount();  // pending + running: combwatch_mapping_queue_depth

  // Retention: every scan that still has a spool dir, oldest first.
  Result<std::vector<RetentionEntry>> RetentionCandidates();
  Status MarkSpoolRemoved(const std::string& scan_id);  // spool_dir = "", spool_bytes = 0

  // PRAGMA integrity_check: "ok", or the problems SQLite lists.
  Result<std::string> IntegrityCheck();

 private:
  HistoryDb(sqlite3* db, std::filesystem::path path, HistoryOptions options);
  Status Exec(const std::string& sql);
  Error Fail(const std::string& what) const;
  Status Migrate();
  // EnqueueJob's work inside the caller's transaction.
  Result<int64_t> InsertJob(const std::string& scan_id, const std::string& backend, const std::string& output_dir,
                            int64_t now_ns);

  sqlite3* db_ = nullptr;
  std::filesystem::path path_;
  HistoryOptions options_;
  int recovered_jobs_ = 0;
  int64_t schema_version_ = kHistorySchemaVersion;  // of the file (older only when opened read-only)
};

// The size of a directory tree in bytes (retention); errors name the path.
Result<int64_t> DirectoryBytes(const std::filesystem::path& dir);

}  // namespace combwatch
