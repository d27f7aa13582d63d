// combwatch map: the full mapping job on a recorded scan (core/mapping,
// core/posegraph): poses.csv, edges.csv, report.json in --out. Two backends:
// local (this process) and slurm (daemon/slurm: a job array of chunk tasks,
// `combwatch map-chunk`, and a merge job, `combwatch map-merge`, both hidden
// subcommands defined here so that every backend builds its options in one
// place, MapOptionsFrom).
#include <sys/resource.h>
#include <unistd.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <memory>
#include <thread>

#include "core/mapping/map_chunks.h"
#include "core/mapping/map_job.h"
#include "core/mosaic/mosaic.h"
#include "daemon/cli/cli_common.h"
#include "daemon/slurm/slurm_map.h"

namespace fs = std::filesystem;

namespace combwatch::cli {
namespace {

// The options of one map. Those that decide the result are MapOptionsJson's:
// stored in the Slurm spool, every stage rebuilds the job from them.
struct MapArgs {
  std::string scan, out;
  int threads = 0, intra_neighbours = MappingOptions{}.intra_neighbours,
      inter_neighbours = MappingOptions{}.inter_neighbours, cache_frames = MappingOptions{}.cache_frames,
      consistency_neighbours = MappingOptions{}.consistency_neighbours,
      consistency_level = MappingOptions{}.consistency_level;
  int solver_threads = GraphOptions{}.threads;
  double lambda_aff = GraphOptions{}.lambda_aff, lambda_rot = GraphOptions{}.lambda_rot, odometry_sigma_px = GraphOptions{}.odometry_sigma_px,
         odometry_step_sigma_px = GraphOptions{}.odometry_step_sigma_px;
  std::string weights = "none";
  std::string mosaic_layers = "plain,seamless,beefree,views";
  bool no_recovery = false, no_mosaic = false, quiet = false;
  // --backend slurm
  std::string backend = "local";
  std::string partition;
  size_t chunk = 64;
  int cpus_per_task = 1;
  std::vector<std::string> sbatch_args;
  bool wait = false;
  double poll_seconds = 1.0;
};

void BindMapOptions(CLI::App& c, MapArgs& a) {
  c.add_option("--intra-neighbours", a.intra_neighbours, "N_r: pairs with the next N frames of the row")
      ->capture_default_str();
  c.add_option("--inter-neighbours", a.inter_neighbours, "N_i: pairs with the N nearest frames (by x) of each adjacent row")
      ->capture_default_str();
  c.add_option("--consistency-neighbours", a.consistency_neighbours,
               "E over the inter-row pairs of this N_i (-1: the graph's own), to compare maps of different N_i")
      ->capture_default_str();
  c.add_option("--consistency-level", a.consistency_level,
               "Pyramid level E is measured at: 0 = full resolution, 1 = half (a quarter of the work)")
      ->check(CLI::Range(0, 3))
      ->capture_default_str();
  c.add_option("--weights", a.weights, "Bee weighting from the scan's heatmaps: none | binary | distance")
      ->capture_default_str();
  c.add_option("--lambda-aff", a.lambda_aff, "Pose graph: scale/shear regularisation weight")->capture_default_str();
  c.add_option("--lambda-rot", a.lambda_rot,
               "Pose graph: weight on the change of rotation between consecutive frames (0: none)")
      ->capture_default_str();
  c.add_option("--odometry-sigma", a.odometry_sigma_px, "Pose graph: odometry prior standard deviation (px)")
      ->capture_default_str();
  c.add_option("--odometry-step-sigma", a.odometry_step_sigma_px,
               "Pose graph: standard deviation (px) of the odometry step between consecutive frames, 0 = none")
      ->capture_default_str();
  c.add_option("--solver-threads", a.solver_threads, "Pose graph: Ceres threads")->capture_default_str();
  c.add_option("--cache-frames", a.cache_frames, "Prepared frames kept in memory (each frame is prepared once when the planned order needs no more)")->capture_default_str();
  c.add_flag("--no-recovery", a.no_recovery, "Do not try to recover inter-row pairs the KLT lost");
  c.add_flag("--no-mosaic", a.no_mosaic, "Do not write the Deep Zoom mosaic");
  c.add_option("--mosaic-layers", a.mosaic_layers,
               "Layers of the optimised poses in the mosaic (plain is 'mosaic'; 'odometry' is always added): "
               "plain, seamless, beefree, views, plain-heat, beefree-heat")
      ->capture_default_str();
}

void Bind(CLI::App& c, MapArgs& a) {
  c.add_option("scan", a.scan, "Scan directory (combwatch-scan/1)")->required();
  c.add_option("--out", a.out, "Output directory (poses.csv, edges.csv, report.json)")->required();
  c.add_option("--threads", a.threads, "Registration threads (default: all cores)");
  BindMapOptions(c, a);
  c.add_flag("-q,--quiet", a.quiet, "No progress or summary");
  c.add_option("--backend", a.backend,
               "local: map in this process; slurm: submit a job array of chunks and a merge job (sbatch)")
      ->capture_default_str()
      ->check(CLI::IsMember({"local", "slurm"}));
  c.add_option("--partition", a.partition, "slurm: the partition (default: the cluster's default)");
  c.add_option("--chunk", a.chunk, "slurm: candidate pairs per array task")->capture_default_str();
  c.add_option("--cpus-per-task", a.cpus_per_task, "slurm: CPUs (registration threads) per chunk task")
      ->capture_default_str();
  c.add_option("--sbatch-arg", a.sbatch_args, "slurm: an extra sbatch argument (repeatable), e.g. --sbatch-arg=--mem=2G")
      ->allow_extra_args(false);
  c.add_flag("--wait", a.wait, "slurm: follow the jobs to the end with progress; exit 0 when the map is committed");
  c.add_option("--poll", a.poll_seconds, "slurm --wait: seconds between looks at the queue")->capture_default_str();
}

// Every option that decides the map, plus the frame cache the tasks should
// use (not threads, backend or queue).
nlohmann::json MapOptionsJson(const MapArgs& a) {
  return {{"intra_neighbours", a.intra_neighbours}, {"inter_neighbours", a.inter_neighbours},
          {"weights", a.weights},                   {"lambda_aff", a.lambda_aff},
          {"lambda_rot", a.lambda_rot},
          {"odometry_sigma_px", a.odometry_sigma_px}, {"odometry_step_sigma_px", a.odometry_step_sigma_px},
          {"consistency_neighbours", a.consistency_neighbours}, {"consistency_level", a.consistency_level},
          {"solver_threads", a.solver_threads},
          {"recovery", !a.no_recovery},             {"mosaic", !a.no_mosaic},
          {"cache_frames", a.cache_frames}, {"mosaic_layers", a.mosaic_layers}};
}

Status MapOptionsFromJson(const nlohmann::json& j, MapArgs* a) {
  try {
    a->intra_neighbours = j.at("intra_neighbours").get<int>();
    a->inter_neighbours = j.at("inter_neighbours").get<int>();
    a->weights = j.at("weights").get<std::string>();
    a->lambda_aff = j.at("lambda_aff").get<double>();
    // Job folders from before the rotation step prior solved without it.
    a->lambda_rot = j.value("lambda_rot", 0.0);
    a->odometry_sigma_px = j.at("odometry_sigma_px").get<double>();
    a->odometry_step_sigma_px = j.at("odometry_step_sigma_px").get<double>();
    a->consistency_neighbours = j.at("consistency_neighbours").get<int>();
    // Job folders from before the level existed measured E at full resolution.
    a->consistency_level = j.value("consistency_level", 0);
    a->solver_threads = j.at("solver_threads").get<int>();
    a->no_recovery = !j.at("recovery").get<bool>();
    a->no_mosaic = !j.at("mosaic").get<bool>();
    a->cache_frames = j.at("cache_frames").get<int>();
    a->mosaic_layers = j.value("mosaic_layers", a->mosaic_layers);  // older job folders have none
  } catch (const nlohmann::json::exception& e) {
    return Error{std::string("map options: ") + e.what()};
  }
  return Status::Ok();
}

// The job's options, the recovery hook included: the one place every backend
// and stage builds them, so that a chunk task registers exactly as the local
// run does.
Result<MapJobOptions> MapOptionsFrom(const MapArgs& a, const Scan& scan) {
  MapJobOptions o;
  o.mapping.threads = a.threads;
  o.mapping.intra_neighbours = a.intra_neighbours;
  o.mapping.inter_neighbours = a.inter_neighbours;
  o.mapping.cache_frames = a.cache_frames;
  o.graph.lambda_aff = a.lambda_aff;
  o.graph.lambda_rot = a.lambda_rot;
  o.graph.odometry_sigma_px = a.odometry_sigma_px;
  o.graph.odometry_step_sigma_px = a.odometry_step_sigma_px;
  o.mapping.consistency_neighbours = a.consistency_neighbours;
  o.mapping.consistency_level = a.consistency_level;
  o.graph.threads = a.solver_threads;
  if (!ParseWeightScheme(a.weights, &o.mapping.weights.scheme)) return Error{"--weights must be none, binary or distance"};
  // Checked before any registration: a bad layer name must not cost a solved map.
  if (auto blends = ParseMosaicBlends(a.mosaic_layers); !blends.ok())
    return Error{"--mosaic-layers: " + blends.error().message};
  if (!a.no_recovery) {
    Status st = UseBeeColonyRecovery(scan.meta, &o.mapping);
    if (!st.ok()) return st.error();
  }
  std::string why;
  if (!o.IsValid(&why)) return Error{why};
  return o;
}

// The outputs of a solved map into `out` (mosaic, poses.csv, edges.csv,
// report.json) and the summary; the exit status.
int WriteMap(const Scan& scan, const MapResult& r, const MapJobOptions& o, const MapArgs& a, const fs::path& out) {
  // The map itself first: a mosaic that fails must not lose the solved poses.
  for (const auto& [name, text] : {std::pair<const char*, std::string>{"poses.csv", PosesCsv(scan, r)},
                                   {"edges.csv", EdgesCsv(r)},
                                   {"report.json", MapReport(scan, r, o).dump(1) + "\n"}}) {
    Status st = WriteText(out / name, text);
    if (!st.ok()) return Fail(st.error().message);
  }
  // The mosaic: the optimised poses' layers and the odometry-only layer.
  std::optional<MosaicReport> mosaic;
  if (!a.no_mosaic) {
    std::vector<std::optional<Affine2>> optimised(scan.frames.size()), odometry(scan.frames.size());
    for (size_t n = 0; n < r.graph.node_frame.size(); ++n) {
      optimised[r.graph.node_frame[n]] = r.solution.poses[n];
      odometry[r.graph.node_frame[n]] = r.graph.odometry[n];
    }
    auto blends = ParseMosaicBlends(a.mosaic_layers);
    if (!blends.ok()) return Fail("--mosaic-layers: " + blends.error().message);
    PhotometryOptions photometry;
    photometry.threads = std::max(1, a.threads);
    std::vector<ScanIssue> photometry_issues;
    auto layers = PoseSetLayers(scan, optimised, *blends, "mosaic", "optimised", photometry, &photometry_issues);
    if (!layers.ok()) {
      // The poses are written: the map is done, without its picture.
      std::fprintf(stderr, "combwatch: no mosaic: %s\n", layers.error().message.c_str());
      return kExitInputDefects;
    }
    MosaicLayer odometry_layer;
    odometry_layer.name = "odometry";
    odometry_layer.label = "odometry only";
    odometry_layer.poses = std::move(odometry);
    layers->push_back(std::move(odometry_layer));
    PrintIssues(photometry_issues);
    MosaicOptions mo;
    auto viewer = FindViewerDir();
    if (viewer.ok()) mo.viewer_dir = *viewer;
    else mo.write_page = false;  // the tiles still get written; the page needs the viewer
    ProgressBar mosaic_bar("mosaic", a.quiet);
    auto m = WriteMosaic(scan, *layers, mo, out, [&](size_t d, size_t t) { mosaic_bar(d, t); });
    if (!m.ok()) {
      std::fprintf(stderr, "combwatch: no mosaic: %s\n", m.error().message.c_str());
      return kExitInputDefects;
    }
    mosaic = *m;
    if (!viewer.ok()) std::fprintf(stderr, "combwatch: no index.html: %s\n", viewer.error().message.c_str());
  }

  PrintIssues(r.issues);
  if (mosaic) PrintIssues(mosaic->issues);
  if (!a.quiet) {
    std::printf("frames %zu, nodes %zu, rows %zu\n", scan.frames.size(), r.graph.node_frame.size(),
                r.graph.rows.rows.size());
    std::printf("intra pairs %zu: %zu edges; inter pairs %zu: %zu edges (%zu recovered)\n", r.intra.candidates,
                r.intra.success, r.inter.candidates, r.inter.success, r.inter.recovered);
    std::printf("E (mean inter-row E_grad): odometry %s, optimised %s\n",
                r.e_odometry ? std::to_string(*r.e_odometry).c_str() : "n/a",
                r.e_optimised ? std::to_string(*r.e_optimised).c_str() : "n/a");
    std::printf("solve %.3f s (%d rounds, %d iterations); register %.1f s; total %.1f s\n", r.solve_seconds,
                r.solution.rounds, r.solution.iterations, r.register_seconds, r.total_seconds);
    std::printf("frames prepared %zu for %zu nodes", r.graph.frames_prepared, r.graph.node_frame.size());
    if (r.graph.planned_peak_frames > size_t(a.cache_frames))
      std::printf(" (the planned order keeps %zu frames alive, --cache-frames is %d: a larger cache prepares each once)",
                  r.graph.planned_peak_frames, a.cache_frames);
    std::printf("\n");
  }
  return r.issues.empty() && (!mosaic || mosaic->issues.empty()) ? 0 : kExitInputDefects;
}

std::string SelfPath() {
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  return ec ? std::string("combwatch") : self.string();
}

fs::path Absolute(const std::string& p) {
  std::error_code ec;
  fs::path a = fs::absolute(p, ec);
  return (ec ? fs::path(p) : a).lexically_normal();
}

slurm::SubmitOptions SubmitOptionsFrom(const MapArgs& a) {
  slurm::SubmitOptions s;
  s.partition = a.partition;
  s.sbatch_args = a.sbatch_args;
  s.cpus_per_task = a.cpus_per_task;
  return s;
}

// Follows a submitted map to its end; 0 when committed, 1 when it failed.
int WaitForMap(const fs::path& out, const slurm::SubmitOptions& so, double poll_seconds, bool quiet) {
  std::string last_line;
  const bool tty = isatty(2);
  int failed_looks = 0;
  for (;;) {
    auto state = slurm::QueryMapState(out, so);
    if (!state.ok()) return Fail(state.error().message);
    const std::string line = state->Summary();
    if (!quiet && line != last_line) {
      if (tty) std::fprintf(stderr, "\r\033[K%s", line.c_str());
      else std::fprintf(stderr, "%s\n", line.c_str());
      std::fflush(stderr);
      last_line = line;
    }
    if (state->overall == slurm::TaskState::kDone) {
      if (!quiet && tty) std::fprintf(stderr, "\n");
      return 0;
    }
    // A merge that just renamed the folder looks failed for an instant: look twice.
    if (state->overall == slurm::TaskState::kFailed && ++failed_looks >= 2) {
      if (!quiet && tty) std::fprintf(stderr, "\n");
      return Fail(out.string() + ": " + line + "; logs in " + (slurm::SpoolDir(state->work_dir) / "logs").string() +
                  "; run the same combwatch map again to resubmit what is missing");
    }
    if (state->overall != slurm::TaskState::kFailed) failed_looks = 0;
    std::this_thread::sleep_for(std::chrono::duration<double>(std::max(0.05, poll_seconds)));
  }
}

// The slurm backend: write the spool, submit, print the job ids.
int RunSlurm(const MapArgs& a, const Scan& scan, const MapJobOptions& o) {
  if (a.chunk == 0) return Fail("--chunk must be > 0");
  const fs::path out = Absolute(a.out);
  const slurm::SubmitOptions so = SubmitOptionsFrom(a);
  std::string why;
  if (!so.IsValid(&why)) return Fail(why);
  std::error_code ec;
  if (fs::exists(out, ec)) {
    // A committed Slurm map of the same options is done; anything else is not ours to overwrite.
    auto previous = slurm::ReadSpool(out);
    if (!previous.ok()) return Fail(out.string() + " exists and is not a Slurm map; choose another --out or remove it");
    if (previous->map_options != MapOptionsJson(a) || previous->scan != Absolute(a.scan).string())
      return Fail(out.string() + " is a finished map of other options or another scan; remove it to map again");
    if (!a.quiet) std::printf("%s: already mapped\n", out.string().c_str());
    return 0;
  }
  auto candidates = BuildCandidatePairs(scan, o.mapping);
  if (!candidates.ok()) return Fail(candidates.error().message);
  slurm::MapSpool spool;
  spool.scan = Absolute(a.scan).string();
  spool.out = out.string();
  spool.map_options = MapOptionsJson(a);
  spool.chunk_pairs = a.chunk;
  spool.candidates = candidates->pairs.size();
  spool.chunks = ChunkCount(spool.candidates, a.chunk);
  spool.command = SelfPath();
  // Slurm's default MaxArraySize is 1001 (task ids 0..1000).
  constexpr size_t kMaxChunks = 1001;
  if (spool.chunks > kMaxChunks)
    return Fail(std::to_string(spool.candidates) + " candidate pairs make " + std::to_string(spool.chunks) +
                " chunks of " + std::to_string(a.chunk) + ", more than Slurm's default MaxArraySize allows (" +
                std::to_string(kMaxChunks) + "); use --chunk " + std::to_string((spool.candidates + kMaxChunks - 1) / kMaxChunks) +
                " or more");
  auto submitted = slurm::SubmitMap(spool, so);
  if (!submitted.ok()) {
    std::fprintf(stderr, "combwatch: %s\n", submitted.error().message.c_str());
    return slurm::IsSubmitFailure(submitted.error()) ? kExitSubmitFailed : kExitFailed;
  }
  const slurm::Submission& sub = submitted->submission;
  if (!a.quiet) {
    if (submitted->already_queued)
      std::printf("already queued: array %s, merge %s (nothing submitted)\n",
                  sub.array_id.empty() ? "-" : sub.array_id.c_str(), sub.merge_id.c_str());
    else
      std::printf("submitted: array %s (%zu of %zu chunks; %zu already done), merge %s\n",
                  sub.array_id.empty() ? "-" : sub.array_id.c_str(), sub.chunks.size(), spool.chunks,
                  submitted->chunks_done, sub.merge_id.c_str());
    std::fflush(stdout);
  }
  if (!a.wait) return 0;
  return WaitForMap(out, so, a.poll_seconds, a.quiet);
}

int Run(const MapArgs& a) {
  auto scan = LoadScan(a.scan);
  if (!scan.ok()) return Fail(scan.error().message);
  auto o = MapOptionsFrom(a, *scan);
  if (!o.ok()) return Fail(o.error().message);
  if (a.backend == "slurm") return RunSlurm(a, *scan, *o);
  if (a.wait || !a.partition.empty() || !a.sbatch_args.empty())
    return Fail("--wait, --partition and --sbatch-arg need --backend slurm");

  std::error_code ec;
  fs::create_directories(a.out, ec);
  if (ec) return Fail(a.out + ": " + ec.message());

  ProgressBar register_bar("register", a.quiet), solve_bar("solve", a.quiet), consistency_bar("consistency", a.quiet);
  auto result = RunMapping(*scan, *o, [&](const std::string& stage, size_t done, size_t total) {
    if (stage == "register") register_bar(done, total);
    else if (stage == "solve") solve_bar(done, total);
    else consistency_bar(done, total);
  });
  if (!result.ok()) return Fail(result.error().message);
  return WriteMap(*scan, *result, *o, a, fs::path(a.out));
}

// The stages inside the Slurm jobs: both read everything from the spool.
struct StageArgs {
  std::string work;
  long task = -1;
  bool quiet = true;
};

struct LoadedSpool {
  slurm::MapSpool spool;
  MapArgs args;
  std::optional<Scan> scan;
  MapJobOptions options;
};

Result<LoadedSpool> LoadStage(const std::string& work, int threads) {
  LoadedSpool l;
  auto spool = slurm::ReadSpool(work);
  if (!spool.ok()) return spool.error();
  l.spool = *spool;
  if (Status st = MapOptionsFromJson(l.spool.map_options, &l.args); !st.ok()) return st.error();
  l.args.threads = threads;
  l.args.quiet = true;
  auto scan = LoadScan(l.spool.scan);
  if (!scan.ok()) return scan.error();
  l.scan = std::move(scan).value();
  auto o = MapOptionsFrom(l.args, *l.scan);
  if (!o.ok()) return o.error();
  l.options = *o;
  return l;
}

// CPU seconds of this process so far (user + system): the job logs say what
// each stage cost, as there is no accounting database to ask.
double CpuSeconds() {
  rusage u{};
  getrusage(RUSAGE_SELF, &u);
  return double(u.ru_utime.tv_sec + u.ru_stime.tv_sec) + 1e-6 * double(u.ru_utime.tv_usec + u.ru_stime.tv_usec);
}

int CpusOfTask() {
  const char* cpus = std::getenv("SLURM_CPUS_PER_TASK");
  const int n = cpus ? std::atoi(cpus) : 0;
  return n > 0 ? n : 1;
}

int RunChunk(const StageArgs& s) {
  long task = s.task;
  if (task < 0) {
    const char* id = std::getenv("SLURM_ARRAY_TASK_ID");
    if (!id) return Fail("map-chunk: no chunk given and SLURM_ARRAY_TASK_ID is not set");
    const std::string text = id;
    if (text.empty() || text.size() > 9 || text.find_first_not_of("0123456789") != std::string::npos)
      return Fail("map-chunk: SLURM_ARRAY_TASK_ID '" + text + "' is not a chunk number");
    task = std::atol(id);
  }
  auto l = LoadStage(s.work, CpusOfTask());
  if (!l.ok()) return Fail(l.error().message);
  const fs::path file = slurm::EdgesDir(s.work) / ChunkFileName(size_t(task));
  const auto started = std::chrono::steady_clock::now();
  Status st = RunMapChunk(*l->scan, l->options.mapping, size_t(task), l->spool.chunk_pairs, file);
  if (!st.ok()) return Fail("chunk " + std::to_string(task) + ": " + st.error().message);
  std::printf("chunk %ld written to %s in %.1f s (cpu %.1f s)\n", task, file.string().c_str(),
              std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count(), CpuSeconds());
  return 0;
}

int RunMerge(const StageArgs& s) {
  auto l = LoadStage(s.work, CpusOfTask());
  if (!l.ok()) return Fail(l.error().message);
  const fs::path work(s.work);
  std::vector<fs::path> files;
  std::string missing;
  for (size_t k = 0; k < l->spool.chunks; ++k) {
    fs::path f = slurm::EdgesDir(work) / ChunkFileName(k);
    std::error_code ec;
    if (fs::exists(f, ec)) files.push_back(f);
    else missing += (missing.empty() ? "" : " ") + std::to_string(k);
  }
  if (!missing.empty()) return Fail("map-merge: chunks without an edge file: " + missing);
  const auto started = std::chrono::steady_clock::now();
  auto graph = MergeChunkFiles(*l->scan, l->options.mapping, files);
  if (!graph.ok()) return Fail(graph.error().message);
  auto result = SolveMapping(*l->scan, l->options, std::move(graph).value());
  if (!result.ok()) return Fail(result.error().message);
  result->total_seconds = result->register_seconds +
                          std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  MapArgs args = l->args;
  args.quiet = false;  // the summary goes to the merge job's log
  const int status = WriteMap(*l->scan, *result, l->options, args, work);
  if (status != 0 && status != kExitInputDefects) return status;
  // The commit: DIR.partial becomes DIR.
  std::error_code ec;
  const fs::path out(l->spool.out);
  if (work.lexically_normal() != slurm::PartialDir(out).lexically_normal())
    return Fail("map-merge: " + work.string() + " is not " + slurm::PartialDir(out).string());
  fs::rename(work, out, ec);
  if (ec) return Fail("cannot commit " + work.string() + " as " + out.string() + ": " + ec.message());
  std::printf("map committed to %s (merge cpu %.1f s)\n", out.string().c_str(), CpuSeconds());
  return status;
}

}  // namespace

void AddMapCommand(CLI::App& app, Subcommands& out) {
  Register<MapArgs>(app, out, "map", "Map a scan: pairwise registration, pose graph, poses/edges/report", Bind, Run);
  // Hidden: what the Slurm jobs run (daemon/slurm/slurm_map.h).
  Register<StageArgs>(
      app, out, "map-chunk", "Slurm stage 1: register one chunk of a submitted map's pairs",
      [](CLI::App& c, StageArgs& s) {
        c.group("");
        c.add_option("work", s.work, "The map's working folder (DIR.partial)")->required();
        c.add_option("task", s.task, "Chunk number (default: $SLURM_ARRAY_TASK_ID)");
      },
      RunChunk);
  Register<StageArgs>(
      app, out, "map-merge", "Slurm stage 2: merge the chunks, solve, write and commit the map",
      [](CLI::App& c, StageArgs& s) {
        c.group("");
        c.add_option("work", s.work, "The map's working folder (DIR.partial)")->required();
      },
      RunMerge);
}

void AddJobsCommand(CLI::App& app, Subcommands& out) {
  struct JobsArgs {
    std::string out;
    bool json = false;
  };
  Register<JobsArgs>(
      app, out, "jobs", "State of a map submitted with --backend slurm (from its folder, squeue and scontrol)",
      [](CLI::App& c, JobsArgs& a) {
        c.add_option("dir", a.out, "The map's --out directory")->required();
        c.add_flag("--json", a.json, "One JSON object instead of text");
      },
      [](const JobsArgs& a) {
        auto state = slurm::QueryMapState(Absolute(a.out), slurm::SubmitOptions{});
        if (!state.ok()) return Fail(state.error().message);
        const slurm::MapState& s = *state;
        if (a.json) {
          nlohmann::json j = {{"state", slurm::TaskStateName(s.overall)},
                              {"chunks", s.chunks},
                              {"chunks_done", s.chunks_done},
                              {"chunks_running", s.chunks_running},
                              {"chunks_pending", s.chunks_pending},
                              {"chunks_failed", s.chunks_failed},
                              {"merge", slurm::TaskStateName(s.merge)},
                              {"merge_reason", s.merge_reason},
                              {"array_id", s.last ? s.last->array_id : ""},
                              {"merge_id", s.last ? s.last->merge_id : ""},
                              {"work_dir", s.work_dir}};
          std::printf("%s\n", j.dump().c_str());
        } else {
          std::printf("%s\n", s.Summary().c_str());
          if (s.last)
            std::printf("jobs: array %s, merge %s; folder %s\n", s.last->array_id.empty() ? "-" : s.last->array_id.c_str(),
                        s.last->merge_id.empty() ? "-" : s.last->merge_id.c_str(), s.work_dir.c_str());
        }
        return s.overall == slurm::TaskState::kFailed ? kExitFailed : 0;
      });
}

}  // namespace combwatch::cli
