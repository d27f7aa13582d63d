#include "daemon/slurm/slurm_map.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <sys/stat.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <fstream>
#include <map>
#include <set>
#include <sstream>

#include "core/clock.h"
#include "core/io/atomic_file.h"
#include "core/mapping/map_chunks.h"

namespace fs = std::filesystem;

namespace combwatch::slurm {

namespace {

constexpr const char* kSlurmPrefix = "slurm: ";


Error SlurmError(const std::string& what) { return Error{kSlurmPrefix + what}; }

std::string FirstLine(const std::string& s) {
  std::string t = s;
  while (!t.empty() && (t.back() == '\n' || t.back() == '\r' || t.back() == ' ')) t.pop_back();
  const size_t nl = t.rfind('\n');
  // sbatch prints the reason last ("sbatch: error: Batch job submission failed: ...").
  return nl == std::string::npos ? t : t.substr(nl + 1);
}

Status WriteTextFile(const fs::path& path, const std::string& text, bool executable) {
  return WriteFileAtomically(path, text, {.sync = true, .mode = mode_t(executable ? 0755 : 0644)});
}

// "0-3,7,9-10" for sbatch --array.
std::string ArrayList(const std::vector<size_t>& chunks) {
  std::string out;
  for (size_t k = 0; k < chunks.size();) {
    size_t r = k;
    while (r + 1 < chunks.size() && chunks[r + 1] == chunks[r] + 1) ++r;
    if (!out.empty()) out += ',';
    out += std::to_string(chunks[k]);
    if (r > k) out += "-" + std::to_string(chunks[r]);
    k = r + 1;
  }
  return out;
}

struct QueuedJob {
  std::string state;   // squeue %T: PENDING, RUNNING, COMPLETING, ...
  std::string reason;  // squeue %r
};

// squeue -r over the given job ids: "array_task" or "jobid" -> state. A job
// that left the queue is absent. An unreachable controller is an error.
Result<std::map<std::string, QueuedJob>> Queued(const std::vector<std::string>& ids, const SubmitOptions& o) {
  std::map<std::string, QueuedJob> out;
  std::string list;
  for (const auto& id : ids) {
    if (id.empty()) continue;
    if (!list.empty()) list += ',';
    list += id;
  }
  if (list.empty()) return out;
  auto r = RunProcess({o.squeue, "-h", "-r", "-o", "%i|%T|%r", "-j", list},
                      std::chrono::duration_cast<std::chrono::milliseconds>(o.command_timeout));
  if (!r.ok()) return SlurmError(r.error().message);
  if (r->status != 0) {
    // Every id unknown (all left the queue long ago) is not a failure.
    if (r->err.find("Invalid job id") != std::string::npos) return out;
    return SlurmError(o.squeue + " failed (status " + std::to_string(r->status) + "): " + FirstLine(r->err));
  }
  std::istringstream lines(r->out);
  std::string line;
  while (std::getline(lines, line)) {
    const size_t a = line.find('|'), b = line.find('|', a == std::string::npos ? a : a + 1);
    if (a == std::string::npos || b == std::string::npos) continue;
    std::string id = line.substr(0, a);
    while (!id.empty() && id.front() == ' ') id.erase(id.begin());
    out[id] = {line.substr(a + 1, b - a - 1), line.substr(b + 1)};
  }
  return out;
}

// "JobState=CANCELLED Reason=DependencyNeverSatisfied" for a job that left
// the queue but slurmctld still remembers (MinJobAge), else "".
std::string FinishedState(const std::string& id, const SubmitOptions& o) {
  auto r = RunProcess({o.scontrol, "-o", "show", "job", id},
                      std::chrono::duration_cast<std::chrono::milliseconds>(o.command_timeout));
  if (!r.ok() || r->status != 0) return "";
  std::string state, reason;
  std::istringstream words(r->out);
  std::string w;
  while (words >> w) {
    if (w.rfind("JobState=", 0) == 0) state = w.substr(9);
    if (w.rfind("Reason=", 0) == 0) reason = w.substr(7);
  }
  if (state.empty()) return "";
  return reason.empty() || reason == "None" ? state : state + " (" + reason + ")";
}

TaskState StateOf(const QueuedJob& j) { return j.state == "PENDING" ? TaskState::kPending : TaskState::kRunning; }

std::vector<std::string> AllIds(const MapSpool& s) {
  std::vector<std::string> ids;
  for (const auto& sub : s.submissions) {
    ids.push_back(sub.array_id);
    ids.push_back(sub.merge_id);
  }
  return ids;
}

// Chunk k is queued in some submission's array.
bool ChunkQueued(const MapSpool& s, const std::map<std::string, QueuedJob>& q, size_t k, TaskState* state) {
  for (const auto& sub : s.submissions) {
    if (sub.array_id.empty()) continue;
    auto it = q.find(sub.array_id + "_" + std::to_string(k));
    if (it != q.end()) {
      if (state) *state = StateOf(it->second);
      return true;
    }
  }
  return false;
}

Result<std::string> ParseJobId(const ProcessOutput& r, const SubmitOptions& o) {
  if (r.status != 0)
    return SlurmError(o.sbatch + " failed (status " + std::to_string(r.status) + "): " + FirstLine(r.err));
  std::string id = FirstLine(r.out);
  if (const size_t semi = id.find(';'); semi != std::string::npos) id = id.substr(0, semi);  // "id;cluster"
  if (id.empty() || id.find_first_not_of("0123456789") != std::string::npos)
    return SlurmError(o.sbatch + " --parsable printed '" + FirstLine(r.out) + "', not a job id");
  return id;
}

std::string DescribeDifference(const nlohmann::json& was, const nlohmann::json& now) {
  for (auto it = now.begin(); it != now.end(); ++it) {
    if (!was.contains(it.key())) return it.key() + " (not set before, now " + it.value().dump() + ")";
    if (was[it.key()] != it.value()) return it.key() + " (was " + was[it.key()].dump() + ", now " + it.value().dump() + ")";
  }
  for (auto it = was.begin(); it != was.end(); ++it)
    if (!now.contains(it.key())) return it.key() + " (was " + it.value().dump() + ", now unset)";
  return "";
}

}  // namespace

std::string ShellQuote(const std::string& s) {
  std::string out = "'";
  for (char c : s) {
    if (c == '\'') out += "'\\''";
    else out += c;
  }
  return out + "'";
}

Result<ProcessOutput> RunProcess(const std::vector<std::string>& argv, std::chrono::milliseconds timeout) {
  if (argv.empty()) return Error{"no program to run"};
  int out_pipe[2], err_pipe[2];
  if (pipe2(out_pipe, O_CLOEXEC) != 0) return Error{std::string("pipe: ") + std::strerror(errno)};
  if (pipe2(err_pipe, O_CLOEXEC) != 0) {
    close(out_pipe[0]);
    close(out_pipe[1]);
    return Error{std::string("pipe: ") + std::strerror(errno)};
  }
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  const pid_t pid = fork();
  if (pid < 0) return Error{std::string("fork: ") + std::strerror(errno)};
  if (pid == 0) {
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    const int devnull = open("/dev/null", O_RDONLY);
    if (devnull >= 0) dup2(devnull, 0);
    dup2(out_pipe[1], 1);
    dup2(err_pipe[1], 2);
    execvp(args[0], args.data());
    const std::string msg = std::string("cannot run ") + argv[0] + ": " + std::strerror(errno) + "\n";
    (void)!write(2, msg.data(), msg.size());
    _exit(127);
  }
  close(out_pipe[1]);
  close(err_pipe[1]);
  ProcessOutput result;
  const auto deadline = std::chrono::steady_clock::now() + timeout;
  pollfd fds[2] = {{out_pipe[0], POLLIN, 0}, {err_pipe[0], POLLIN, 0}};
  int open_fds = 2;
  bool timed_out = false;
  while (open_fds > 0) {
    const auto left = std::chrono::duration_cast<std::chrono::milliseconds>(deadline - std::chrono::steady_clock::now());
    if (left.count() <= 0) {
      timed_out = true;
      break;
    }
    const int n = poll(fds, 2, int(std::min<int64_t>(left.count(), 1000)));
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) break;
    for (int k = 0; k < 2; ++k) {
      if (fds[k].fd < 0 || !(fds[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
      char buf[4096];
      const ssize_t got = read(fds[k].fd, buf, sizeof buf);
      if (got > 0) {
        (k == 0 ? result.out : result.err).append(buf, size_t(got));
      } else if (got == 0 || errno != EINTR) {
        close(fds[k].fd);
        fds[k].fd = -1;
        --open_fds;
      }
    }
  }
  for (auto& f : fds)
    if (f.fd >= 0) close(f.fd);
  if (timed_out) kill(pid, SIGKILL);
  int status = 0;
  while (waitpid(pid, &status, 0) < 0 && errno == EINTR) {
  }
  if (timed_out) return Error{argv[0] + " did not finish within " + std::to_string(timeout.count() / 1000) + " s"};
  result.status = WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
  if (result.status == 127 && result.err.rfind("cannot run ", 0) == 0) return Error{FirstLine(result.err)};
  return result;
}

bool SubmitOptions::IsValid(std::string* error) const {
  if (cpus_per_task < 1 || cpus_per_task > 1024) { *error = "cpus per task must be in 1..1024"; return false; }
  if (partition.find_first_of(" \t\n'\"") != std::string::npos) { *error = "partition '" + partition + "' has blanks or quotes"; return false; }
  for (const auto& a : sbatch_args) {
    if (a.empty()) { *error = "an empty sbatch argument"; return false; }
    if (a.rfind("--array", 0) == 0 || a.rfind("--dependency", 0) == 0 || a.rfind("--output", 0) == 0 ||
        a.rfind("--parsable", 0) == 0 || a == "-a" || a == "-d" || a == "-o") {
      *error = "sbatch argument '" + a + "' is set by combwatch itself";
      return false;
    }
  }
  if (sbatch.empty() || squeue.empty() || scontrol.empty()) { *error = "empty Slurm command"; return false; }
  return true;
}

nlohmann::json MapSpool::ToJson() const {
  nlohmann::json subs = nlohmann::json::array();
  for (const auto& s : submissions)
    subs.push_back({{"array_id", s.array_id}, {"merge_id", s.merge_id}, {"chunks", s.chunks}, {"submitted_ns", s.submitted_ns}});
  return {{"format", kSpoolFormat}, {"scan", scan},         {"out", out},
          {"map_options", map_options}, {"chunk_pairs", chunk_pairs}, {"candidates", candidates},
          {"chunks", chunks},       {"command", command}, {"submissions", subs}};
}

Result<MapSpool> MapSpool::FromJson(const nlohmann::json& j, const std::string& source) {
  try {
    if (!j.is_object() || j.value("format", "") != kSpoolFormat)
      return Error{source + ": not a " + std::string(kSpoolFormat) + " spool"};
    MapSpool s;
    s.scan = j.at("scan").get<std::string>();
    s.out = j.at("out").get<std::string>();
    s.map_options = j.at("map_options");
    s.chunk_pairs = j.at("chunk_pairs").get<size_t>();
    s.candidates = j.at("candidates").get<size_t>();
    s.chunks = j.at("chunks").get<size_t>();
    s.command = j.at("command").get<std::string>();
    for (const auto& sub : j.at("submissions")) {
      Submission x;
      x.array_id = sub.at("array_id").get<std::string>();
      x.merge_id = sub.at("merge_id").get<std::string>();
      x.chunks = sub.at("chunks").get<std::vector<size_t>>();
      x.submitted_ns = sub.at("submitted_ns").get<int64_t>();
      s.submissions.push_back(std::move(x));
    }
    if (s.chunk_pairs == 0) return Error{source + ": chunk_pairs must be > 0"};
    return s;
  } catch (const nlohmann::json::exception& e) {
    return Error{source + ": " + e.what()};
  }
}

fs::path PartialDir(const fs::path& out) {
  fs::path o = out;
  if (!o.has_filename()) o = o.parent_path();  // "DIR/" -> "DIR"
  return o.string() + ".partial";
}
fs::path SpoolDir(const fs::path& work) { return work / "slurm"; }
fs::path EdgesDir(const fs::path& work) { return work / "slurm" / "edges"; }

Result<fs::path> FindWorkDir(const fs::path& out) {
  std::error_code ec;
  fs::path o = out;
  if (!o.has_filename()) o = o.parent_path();
  if (fs::exists(SpoolDir(o) / "job.json", ec)) return o;
  if (fs::exists(SpoolDir(PartialDir(o)) / "job.json", ec)) return PartialDir(o);
  return Error{o.string() + ": no Slurm map here (neither " + (SpoolDir(o) / "job.json").string() + " nor " +
               (SpoolDir(PartialDir(o)) / "job.json").string() + ")"};
}

Result<MapSpool> ReadSpool(const fs::path& work) {
  const fs::path path = SpoolDir(work) / "job.json";
  std::ifstream in(path);
  if (!in) return Error{path.string() + ": cannot read"};
  nlohmann::json j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded()) return Error{path.string() + ": not JSON"};
  return MapSpool::FromJson(j, path.string());
}

Status WriteSpool(const fs::path& work, const MapSpool& spool) {
  return WriteTextFile(SpoolDir(work) / "job.json", spool.ToJson().dump(1) + "\n", false);
}

bool IsSubmitFailure(const Error& e) { return e.message.rfind(kSlurmPrefix, 0) == 0; }

Result<SubmitResult> SubmitMap(const MapSpool& wanted, const SubmitOptions& o) {
  std::string why;
  if (!o.IsValid(&why)) return Error{"slurm options: " + why};
  if (wanted.chunks == 0) return Error{"nothing to map: the scan has no candidate pair"};
  const fs::path work = PartialDir(wanted.out);
  std::error_code ec;
  for (const fs::path& d : {EdgesDir(work), SpoolDir(work) / "logs"}) {
    fs::create_directories(d, ec);
    if (ec) return Error{d.string() + ": " + ec.message()};
  }

  MapSpool spool = wanted;
  spool.submissions.clear();
  if (fs::exists(SpoolDir(work) / "job.json", ec)) {
    auto previous = ReadSpool(work);
    if (!previous.ok()) return previous.error();
    const std::string where = (SpoolDir(work) / "job.json").string();
    auto refuse = [&](const std::string& what) {
      return Error{where + ": submitted before with other options: " + what +
                   "; use the same options, or remove " + work.string() + " to start over"};
    };
    if (previous->scan != wanted.scan) return refuse("scan (was " + previous->scan + ", now " + wanted.scan + ")");
    if (previous->map_options != wanted.map_options)
      return refuse(DescribeDifference(previous->map_options, wanted.map_options));
    if (previous->chunk_pairs != wanted.chunk_pairs)
      return refuse("chunk (was " + std::to_string(previous->chunk_pairs) + ", now " +
                    std::to_string(wanted.chunk_pairs) + ")");
    if (previous->candidates != wanted.candidates)
      return refuse("the candidate pairs (" + std::to_string(previous->candidates) + ", now " +
                    std::to_string(wanted.candidates) + "): the scan changed");
    spool.submissions = previous->submissions;
  }

  auto queued = Queued(AllIds(spool), o);
  if (!queued.ok()) return queued.error();
  SubmitResult result;
  if (!spool.submissions.empty()) {
    const Submission& last = spool.submissions.back();
    // A chunk that left the queue without its file means the merge waits in vain
    // (slurmctld cancels it a moment later): resubmit now rather than wait for that.
    bool chunk_lost = false;
    for (const auto& sub : spool.submissions)
      for (size_t k : sub.chunks)
        chunk_lost = chunk_lost || (!fs::exists(EdgesDir(work) / ChunkFileName(k), ec) && !ChunkQueued(spool, *queued, k, nullptr));
    auto it = queued->find(last.merge_id);
    if (it != queued->end()) {
      if (!chunk_lost && it->second.reason.find("DependencyNeverSatisfied") == std::string::npos) {
        result.submission = last;
        result.already_queued = true;
        return result;
      }
      // Waits for a chunk that failed: it never runs.
      (void)RunProcess({o.scancel, last.merge_id}, std::chrono::duration_cast<std::chrono::milliseconds>(o.command_timeout));
    }
  }

  // Chunks to submit: no edge file and not queued by an earlier array.
  std::vector<size_t> todo;
  std::vector<std::string> still_queued_arrays;
  for (size_t k = 0; k < spool.chunks; ++k) {
    if (fs::exists(EdgesDir(work) / ChunkFileName(k), ec)) {
      ++result.chunks_done;
      continue;
    }
    if (ChunkQueued(spool, *queued, k, nullptr)) continue;
    todo.push_back(k);
  }
  // The merge waits for the tasks of earlier arrays one by one ("A_k"): a
  // whole earlier array never satisfies afterok once one of its tasks failed.
  for (const auto& sub : spool.submissions) {
    if (sub.array_id.empty()) continue;
    for (size_t k : sub.chunks) {
      const std::string task = sub.array_id + "_" + std::to_string(k);
      if (queued->count(task)) still_queued_arrays.push_back(task);
    }
  }

  const fs::path spool_dir = SpoolDir(work);
  Status st = WriteTextFile(spool_dir / "chunk.sh",
                            "#!/bin/sh\n# combwatch: one chunk of the pairwise registration (job array task)\nexec " +
                                ShellQuote(spool.command) + " map-chunk " + ShellQuote(work.string()) +
                                " \"$SLURM_ARRAY_TASK_ID\"\n",
                            true);
  if (!st.ok()) return st.error();
  st = WriteTextFile(spool_dir / "merge.sh",
                     "#!/bin/sh\n# combwatch: merge the chunks' edges, solve, mosaic, report; commit the map\nexec " +
                         ShellQuote(spool.command) + " map-merge " + ShellQuote(work.string()) + "\n",
                     true);
  if (!st.ok()) return st.error();

  const std::string name = "combwatch-map-" + fs::path(spool.out).filename().string();
  auto common = [&](std::vector<std::string>& argv) {
    argv.push_back("--job-name=" + name);
    argv.push_back("--cpus-per-task=" + std::to_string(o.cpus_per_task));
    if (!o.partition.empty()) argv.push_back("--partition=" + o.partition);
    for (const auto& a : o.sbatch_args) argv.push_back(a);
  };
  const auto timeout = std::chrono::duration_cast<std::chrono::milliseconds>(o.command_timeout);
  Submission sub;
  sub.submitted_ns = RealtimeNowNs();
  if (!todo.empty()) {
    std::vector<std::string> argv = {o.sbatch, "--parsable", "--array=" + ArrayList(todo),
                                     "--output=" + (spool_dir / "logs" / "chunk-%a.log").string()};
    common(argv);
    argv.push_back((spool_dir / "chunk.sh").string());
    auto r = RunProcess(argv, timeout);
    if (!r.ok()) return SlurmError(r.error().message);
    auto id = ParseJobId(*r, o);
    if (!id.ok()) return id.error();
    sub.array_id = *id;
    sub.chunks = todo;
    still_queued_arrays.push_back(sub.array_id);
    // Recorded at once: a failing merge submission must not lose the array.
    spool.submissions.push_back(sub);
    if (Status w = WriteSpool(work, spool); !w.ok()) return w.error();
    spool.submissions.pop_back();
  }
  std::vector<std::string> argv = {o.sbatch, "--parsable",
                                   "--output=" + (spool_dir / "logs" / "merge-%j.log").string()};
  if (!still_queued_arrays.empty()) {
    std::string dep = "--dependency=afterok";
    for (const auto& a : still_queued_arrays) dep += ":" + a;
    argv.push_back(dep);
    argv.push_back("--kill-on-invalid-dep=yes");
  }
  common(argv);
  argv.push_back((spool_dir / "merge.sh").string());
  auto r = RunProcess(argv, timeout);
  Result<std::string> merge_id = r.ok() ? ParseJobId(*r, o) : Result<std::string>(SlurmError(r.error().message));
  if (merge_id.ok()) sub.merge_id = *merge_id;
  if (!sub.array_id.empty() || merge_id.ok()) spool.submissions.push_back(sub);
  if (Status w = WriteSpool(work, spool); !w.ok()) return w.error();
  if (!merge_id.ok()) return merge_id.error();
  result.submission = sub;
  return result;
}

std::string MapState::Summary() const {
  std::ostringstream o;
  o << TaskStateName(overall) << ": chunks " << chunks_done << "/" << chunks << " done";
  if (chunks_running) o << ", " << chunks_running << " running";
  if (chunks_pending) o << ", " << chunks_pending << " pending";
  if (!chunks_failed.empty()) {
    o << ", " << chunks_failed.size() << " failed (";
    for (size_t k = 0; k < chunks_failed.size() && k < 10; ++k) o << (k ? " " : "") << chunks_failed[k];
    if (chunks_failed.size() > 10) o << " ...";
    o << ")";
  }
  o << "; merge " << TaskStateName(merge);
  if (!merge_reason.empty()) o << " (" << merge_reason << ")";
  return o.str();
}

Result<MapState> QueryMapState(const fs::path& out, const SubmitOptions& o) {
  auto work = FindWorkDir(out);
  if (!work.ok()) return work.error();
  auto spool = ReadSpool(*work);
  if (!spool.ok()) return spool.error();
  MapState s;
  s.work_dir = work->string();
  s.chunks = spool->chunks;
  std::error_code ec;
  const bool committed = *work != PartialDir(spool->out) && fs::exists(fs::path(*work) / "report.json", ec);
  if (committed) {
    s.overall = s.merge = TaskState::kDone;
    s.chunks_done = s.chunks;
    if (!spool->submissions.empty()) s.last = spool->submissions.back();
    return s;
  }
  auto queued = Queued(AllIds(*spool), o);
  if (!queued.ok()) return queued.error();
  std::set<size_t> submitted;
  for (const auto& sub : spool->submissions) submitted.insert(sub.chunks.begin(), sub.chunks.end());
  for (size_t k = 0; k < s.chunks; ++k) {
    TaskState st;
    if (fs::exists(EdgesDir(*work) / ChunkFileName(k), ec)) ++s.chunks_done;
    else if (ChunkQueued(*spool, *queued, k, &st)) (st == TaskState::kRunning ? s.chunks_running : s.chunks_pending)++;
    else if (submitted.count(k)) s.chunks_failed.push_back(k);
  }
  if (spool->submissions.empty()) return s;
  s.last = spool->submissions.back();
  const std::string& merge = s.last->merge_id;
  if (auto it = queued->find(merge); !merge.empty() && it != queued->end()) {
    s.merge = StateOf(it->second);
    if (it->second.reason != "None") s.merge_reason = it->second.reason;
  } else if (!merge.empty()) {
    s.merge = TaskState::kFailed;
    s.merge_reason = FinishedState(merge, o);
    if (s.merge_reason.empty()) s.merge_reason = "left the queue without committing the map";
  }
  if (!s.chunks_failed.empty() || s.merge == TaskState::kFailed || s.merge == TaskState::kUnsubmitted) {
    // The merge may have committed (renamed the folder) and left the queue
    // between the looks above: then the map is done, not failed.
    const fs::path final_dir(spool->out);
    if (fs::exists(final_dir / "report.json", ec) && fs::exists(SpoolDir(final_dir) / "job.json", ec)) {
      s.overall = s.merge = TaskState::kDone;
      s.chunks_done = s.chunks;
      s.chunks_failed.clear();
      s.chunks_running = s.chunks_pending = 0;
      s.merge_reason.clear();
      s.work_dir = final_dir.string();
      return s;
    }
    s.overall = TaskState::kFailed;
  }
  else if (s.chunks_running || s.merge == TaskState::kRunning)
    s.overall = TaskState::kRunning;
  else
    s.overall = TaskState::kPending;
  return s;
}

}  // namespace combwatch::slurm
