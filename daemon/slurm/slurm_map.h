// The Slurm backend of the mapping job: the spool of a submitted map, its
// submission through `sbatch` (a job array of chunk tasks, then a merge job
// that depends on it) and its state from the spool's files plus `squeue` /
// `scontrol` (no accounting database needed). The stages themselves are
// core/mapping/map_chunks.h; the `combwatch map-chunk` and `map-merge`
// subcommands run them inside the jobs.
//
// Layout. A map to DIR is worked on in DIR.partial/ and committed by the
// merge job renaming DIR.partial to DIR (the local worker's convention: a
// DIR that exists is a finished map; rename = commit):
//   DIR.partial/slurm/job.json         the spool (MapSpool): scan, options,
//                                       chunking, every submission's job ids
//   DIR.partial/slurm/chunk.sh         the array task: combwatch map-chunk
//   DIR.partial/slurm/merge.sh         the merge job:  combwatch map-merge
//   DIR.partial/slurm/edges/chunk-K.edges   chunk K's pairs (written atomically)
//   DIR.partial/slurm/logs/chunk-K.log, merge-<jobid>.log
// The folder must be on a filesystem every node sees at the same path.
//
// Resubmission (SubmitMap on a spool that exists): the options that decide
// the result (scan, map options, chunk size) must equal the stored ones, or
// it is refused naming the first difference; partition and sbatch arguments
// may change. While the last merge job is still queued and no chunk has been
// lost, nothing is submitted (the running submission is returned); a merge
// job waiting for a lost chunk is cancelled. Otherwise only the chunks with no
// edge file that are not queued are submitted, plus a new merge job.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

#include "core/enum_names.h"
#include "core/result.h"

namespace combwatch::slurm {

inline constexpr const char* kSpoolFormat = "combwatch-slurm-map/1";

struct Submission {
  std::string array_id;         // "" when no chunk needed submitting
  std::string merge_id;
  std::vector<size_t> chunks;   // the array's task ids = chunk numbers
  int64_t submitted_ns = 0;
};

struct MapSpool {
  std::string scan;             // absolute path of the scan directory
  std::string out;              // absolute path of the final map directory (DIR)
  nlohmann::json map_options;   // every option that decides the result (compared on resubmission)
  size_t chunk_pairs = 0;
  size_t candidates = 0;
  size_t chunks = 0;
  std::string command;          // the combwatch binary the jobs run
  std::vector<Submission> submissions;

  nlohmann::json ToJson() const;
  static Result<MapSpool> FromJson(const nlohmann::json& j, const std::string& source);
};

std::filesystem::path PartialDir(const std::filesystem::path& out);  // DIR.partial
std::filesystem::path SpoolDir(const std::filesystem::path& work);    // work/slurm
std::filesystem::path EdgesDir(const std::filesystem::path& work);    // work/slurm/edges
// DIR's spool: DIR.partial/slurm while it runs, DIR/slurm once merged. Error
// when neither exists.
Result<std::filesystem::path> FindWorkDir(const std::filesystem::path& out);
Result<MapSpool> ReadSpool(const std::filesystem::path& work);
Status WriteSpool(const std::filesystem::path& work, const MapSpool& spool);

struct SubmitOptions {
  std::string partition;                 // empty: the cluster's default partition
  std::vector<std::string> sbatch_args;  // passed to both sbatch calls, before the script
  int cpus_per_task = 1;                 // registration threads per chunk task
  std::string sbatch = "sbatch";         // the programs (tests and odd installs)
  std::string squeue = "squeue";
  std::string scontrol = "scontrol";
  std::string scancel = "scancel";
  std::chrono::seconds command_timeout{60};

  bool IsValid(std::string* error) const;
};

// What SubmitMap did.
struct SubmitResult {
  Submission submission;
  bool already_queued = false;  // the previous submission is still queued: nothing new
  size_t chunks_done = 0;       // chunks that had their edge file already
};

// sbatch failing (the controller unreachable, a bad partition, ...) is a
// SubmitError: the spool is left as it was, so submitting again later is safe.
struct SubmitError {
  std::string message;
};

// Submits (or resubmits, see above) the map described by `spool` (its
// submissions ignored) into work = PartialDir(spool.out). The caller has
// checked that DIR itself does not exist. Errors: bad options, a spool whose
// options differ, files that cannot be written: Error; sbatch failing:
// Error with the message prefixed by "sbatch: ".
Result<SubmitResult> SubmitMap(const MapSpool& spool, const SubmitOptions& options);
bool IsSubmitFailure(const Error& e);  // the error came from sbatch/squeue (try again later)

// The state of a submitted map, from the files and the queue.
enum class TaskState { kUnsubmitted, kPending, kRunning, kDone, kFailed };
inline constexpr EnumName<TaskState> kTaskStateNames[] = {
    {TaskState::kUnsubmitted, "unsubmitted"}, {TaskState::kPending, "pending"}, {TaskState::kRunning, "running"},
    {TaskState::kDone, "done"}, {TaskState::kFailed, "failed"}};
constexpr std::span<const EnumName<TaskState>> EnumNames(TaskState) { return kTaskStateNames; }
inline const char* TaskStateName(TaskState v) { return NameOf(v); }

struct MapState {
  TaskState overall = TaskState::kUnsubmitted;  // done = DIR committed
  size_t chunks = 0, chunks_done = 0, chunks_running = 0, chunks_pending = 0;
  std::vector<size_t> chunks_failed;            // submitted, no edge file, no longer queued
  TaskState merge = TaskState::kUnsubmitted;
  std::string merge_reason;                     // squeue's reason / scontrol's state for the merge job
  std::optional<Submission> last;               // the last submission
  std::string work_dir;
  std::string Summary() const;                  // one line: "running: chunks 3/8 done, 2 running, ..."
};

// Reads DIR's spool and asks squeue (and scontrol for jobs that left the
// queue) about the last submission's jobs. An unreachable controller is an
// error (a Slurm failure: IsSubmitFailure).
Result<MapState> QueryMapState(const std::filesystem::path& out, const SubmitOptions& options);

// A program's run: exit status (or 128 + signal), stdout, stderr.
struct ProcessOutput {
  int status = 0;
  std::string out, err;
};
// Runs argv (PATH lookup) without a shell; error when it cannot start or
// runs past the timeout (then it is killed).
Result<ProcessOutput> RunProcess(const std::vector<std::string>& argv, std::chrono::milliseconds timeout);

// Single-quoted for sh.
std::string ShellQuote(const std::string& s);

}  // namespace combwatch::slurm
