#include "core/mapping/map_graph.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <future>
#include <list>
#include <memory>
#include <mutex>
#include <set>
#include <thread>
#include <unordered_map>

#include "core/registration/abc.h"

namespace combwatch {

bool MappingOptions::IsValid(std::string* error) const {
  std::string why;
  if (intra_neighbours < 1 || intra_neighbours > 8) { *error = "intra_neighbours must be in 1..8"; return false; }
  if (inter_neighbours < 0 || inter_neighbours > 16) { *error = "inter_neighbours must be in 0..16"; return false; }
  if (consistency_neighbours < -1 || consistency_neighbours > 16) {
    *error = "consistency_neighbours must be in -1..16";
    return false;
  }
  if (!(row_change_fraction > 0 && row_change_fraction < 1)) { *error = "row_change_fraction must be in (0, 1)"; return false; }
  if (threads < 0 || threads > 256) { *error = "threads must be in 0..256"; return false; }
  if (cache_frames < 2 || cache_frames > 4096) { *error = "cache_frames must be in 2..4096"; return false; }
  if (!intra_klt.IsValid(&why)) { *error = "intra_klt: " + why; return false; }
  if (!inter_klt.IsValid(&why)) { *error = "inter_klt: " + why; return false; }
  if (!preprocess.IsValid(&why)) { *error = "preprocess: " + why; return false; }
  if (!weights.IsValid(&why)) { *error = "weights: " + why; return false; }
  if (preprocess.levels < std::max(intra_klt.levels, inter_klt.levels)) {
    *error = "preprocess.levels must be >= the KLTs' levels";
    return false;
  }
  if (recover && recover_name.empty()) { *error = "recover_name must not be empty with a recovery hook"; return false; }
  return true;
}

namespace {

struct Prepared {
  std::shared_ptr<const PreparedFrame> frame;  // null when the frame did not load
  cv::Mat heatmap;                             // CV_8UC1 or empty
};

// A bounded LRU of prepared frames shared by the workers. A frame being
// prepared by one thread is waited for by the others (one preparation per
// miss); an evicted frame stays alive while a worker holds it.
class FrameLru {
 public:
  FrameLru(const Scan& scan, const MappingOptions& options, size_t capacity)
      : scan_(scan), options_(options), capacity_(capacity) {}

  Prepared Get(size_t k) {
    std::shared_future<Prepared> future;
    std::promise<Prepared> promise;
    bool load = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      auto it = entries_.find(k);
      if (it != entries_.end()) {
        order_.splice(order_.begin(), order_, it->second.position);
        future = it->second.value;
      } else {
        future = promise.get_future().share();
        order_.push_front(k);
        entries_[k] = {future, order_.begin()};
        load = true;
        while (entries_.size() > capacity_) {
          entries_.erase(order_.back());
          order_.pop_back();
        }
      }
    }
    if (load) promise.set_value(Load(k));
    return future.get();
  }

  std::vector<ScanIssue> TakeIssues() {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::move(issues_);
  }
  size_t prepared() const { return prepared_; }
  double prepare_seconds() const { return prepare_ns_ * 1e-9; }

 private:
  struct Entry {
    std::shared_future<Prepared> value;
    std::list<size_t>::iterator position;
  };

  void Issue(size_t k, const std::string& message) {
    std::lock_guard<std::mutex> lock(mutex_);
    // A frame evicted and loaded again would report twice.
    if (reported_.insert(k).second) issues_.push_back({"frames/" + scan_.frames[k].file, 0, message});
  }

  Prepared Load(size_t k) {
    const auto t0 = std::chrono::steady_clock::now();
    Prepared out;
    Result<cv::Mat> image = LoadFrameImage(scan_, k);
    if (!image.ok()) {
      Issue(k, image.error().message);
      return out;
    }
    cv::Mat weight;
    if (scan_.has_heatmaps) {
      Result<cv::Mat> heat = LoadHeatmap(scan_, k);
      if (heat.ok()) {
        out.heatmap = *heat;
        if (options_.weights.scheme != WeightScheme::kNone) weight = BeeWeightFromHeatmap(*heat, options_.weights);
      } else {
        Issue(k, "heatmap: " + heat.error().message);
      }
    }
    Result<PreparedFrame> prepared = PrepareFrame(*image, weight, options_.preprocess);
    if (!prepared.ok()) {
      Issue(k, prepared.error().message);
      return out;
    }
    out.frame = std::make_shared<const PreparedFrame>(std::move(prepared).value());
    ++prepared_;
    prepare_ns_ += std::chrono::duration_cast<std::chrono::nanoseconds>(std::chrono::steady_clock::now() - t0).count();
    return out;
  }

  const Scan& scan_;
  const MappingOptions& options_;
  const size_t capacity_;
  std::mutex mutex_;
  std::list<size_t> order_;  // most recent first
  std::unordered_map<size_t, Entry> entries_;
  std::vector<ScanIssue> issues_;
  std::set<size_t> reported_;
  std::atomic<size_t> prepared_{0};
  std::atomic<int64_t> prepare_ns_{0};
};

int ThreadCount(int requested, size_t jobs) {
  int threads = requested > 0 ? requested : int(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, std::min<int>(threads, int(std::max<size_t>(jobs, 1))));
}

// Runs body(q) for q in [0, count) on `threads` threads, in order of q (so
// the LRU sees the sweep), reporting progress.
template <typename Body>
void ParallelInOrder(size_t count, int threads, const MappingProgress& progress, Body body) {
  std::atomic<size_t> next{0}, done{0};
  std::mutex progress_mutex;
  auto worker = [&]() {
    for (size_t q = next++; q < count; q = next++) {
      body(q);
      const size_t finished = ++done;
      if (progress) {
        std::lock_guard<std::mutex> lock(progress_mutex);
        progress(finished, count);
      }
    }
  };
  std::vector<std::thread> pool;
  for (int t = 1; t < threads; ++t) pool.emplace_back(worker);
  worker();
  for (auto& t : pool) t.join();
}

double OdometryX(const MapGraph& g, int node) { return g.odometry[size_t(node)].tx; }

}  // namespace

std::array<double, 4> OverlapBox(const Affine2& T_ij, int width, int height) {
  double u0 = width, v0 = height, u1 = -1, v1 = -1;
  const int step = 16;
  for (int v = 0; v < height + step - 1; v += step) {
    const double vv = std::min(v, height - 1);
    for (int u = 0; u < width + step - 1; u += step) {
      const double uu = std::min(u, width - 1);
      double x, y;
      T_ij.Apply(uu, vv, &x, &y);
      if (x < 0 || y < 0 || x > width - 1 || y > height - 1) continue;
      u0 = std::min(u0, uu);
      v0 = std::min(v0, vv);
      u1 = std::max(u1, uu);
      v1 = std::max(v1, vv);
    }
  }
  if (u1 <= u0 || v1 <= v0) return {0, 0, 0, 0};
  return {u0, v0, u1, v1};
}

Status UseBeeColonyRecovery(const ScanMeta& meta, MappingOptions* options) {
  AbcOptions abc;
  constexpr double kCellMm = 5.4;  // worker cell width across flats (Apis mellifera)
  abc.cell_px = kCellMm * 1000.0 / meta.pixel_size_um;
  std::string why;
  if (!abc.IsValid(&why)) return Error{"bee colony: " + why};
  const KltOptions inter = options->inter_klt;
  options->recover = [abc, inter](const PreparedFrame& fi, const PreparedFrame& fj,
                                  const Affine2& start) -> std::optional<KltResult> {
    auto r = AbcRecover(fi, fj, start, abc, inter);
    if (!r.ok() || r->ambiguous || !r->klt.success) return std::nullopt;
    return r->klt;
  };
  options->recover_name = "abc";
  return Status::Ok();
}

Result<MapGraph> BuildMapGraph(const Scan& scan, const MappingOptions& options, const MappingProgress& progress) {
  const auto started = std::chrono::steady_clock::now();
  auto g = BuildCandidatePairs(scan, options);
  if (!g.ok()) return g.error();
  Status st = RegisterCandidatePairs(scan, options, &*g, 0, g->pairs.size(), progress);
  if (!st.ok()) return st.error();
  g->seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return g;
}

Result<MapGraph> BuildCandidatePairs(const Scan& scan, const MappingOptions& options) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"mapping options: " + why};
  MapGraph g;
  g.rows = AssignRows(scan, options.row_change_fraction);
  g.frame_node.assign(scan.frames.size(), -1);
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    if (g.rows.row_of[k] < 0) {
      g.issues.push_back({"frames.csv", 0,
                          "frame " + std::to_string(scan.frames[k].index) + " has no position: not mapped"});
      continue;
    }
    const auto t = *scan.OdometryPx(k);
    g.frame_node[k] = int(g.node_frame.size());
    g.node_frame.push_back(k);
    g.odometry.push_back(Affine2::Translation(t[0], t[1]));
  }
  if (g.node_frame.empty()) return Error{scan.dir.string() + ": no positioned frame to map"};

  // Candidate pairs, one group per row r (its intra pairs and the inter pairs
  // with row r - 1), each group swept along x, alternating direction so a
  // group starts where the previous one ended.
  auto make_pair = [&](size_t a, size_t b, PairKind kind) {
    if (a > b) std::swap(a, b);
    MapPair p;
    p.i = scan.frames[a].index;
    p.j = scan.frames[b].index;
    p.node_i = g.frame_node[a];
    p.node_j = g.frame_node[b];
    p.kind = kind;
    const Affine2& oi = g.odometry[size_t(p.node_i)];
    const Affine2& oj = g.odometry[size_t(p.node_j)];
    p.T_odometry = Affine2::Translation(oj.tx - oi.tx, oj.ty - oi.ty);
    return p;
  };
  for (size_t r = 0; r < g.rows.rows.size(); ++r) {
    std::vector<MapPair> group;
    const auto& row = g.rows.rows[r];
    for (size_t a = 0; a < row.size(); ++a)
      for (int n = 1; n <= options.intra_neighbours && a + size_t(n) < row.size(); ++n)
        group.push_back(make_pair(row[a], row[a + size_t(n)], PairKind::kIntra));
    if (r > 0 && options.inter_neighbours > 0) {
      const auto& above = g.rows.rows[r - 1];
      std::set<std::pair<size_t, size_t>> seen;
      auto nearest = [&](size_t k, const std::vector<size_t>& other) {
        const double x = OdometryX(g, g.frame_node[k]);
        std::vector<size_t> sorted = other;
        const size_t n = std::min(sorted.size(), size_t(options.inter_neighbours));
        std::partial_sort(sorted.begin(), sorted.begin() + long(n), sorted.end(), [&](size_t p, size_t q) {
          return std::abs(OdometryX(g, g.frame_node[p]) - x) < std::abs(OdometryX(g, g.frame_node[q]) - x);
        });
        sorted.resize(n);
        return sorted;
      };
      // Frames whose odometry footprints do not intersect share nothing to
      // register (and the recovery's window of a few cells cannot bridge a
      // missing overlap): not candidates. Rows that are adjacent in capture
      // order but not on the comb (a scan resumed further down) then have no
      // inter-row pairs instead of a row's worth of certain failures.
      auto add = [&](size_t a, size_t b) {
        const auto& oa = g.odometry[size_t(g.frame_node[a])];
        const auto& ob = g.odometry[size_t(g.frame_node[b])];
        if (std::abs(ob.tx - oa.tx) >= scan.meta.width || std::abs(ob.ty - oa.ty) >= scan.meta.height) return;
        seen.insert({std::min(a, b), std::max(a, b)});
      };
      for (size_t k : row)
        for (size_t m : nearest(k, above)) add(k, m);
      for (size_t k : above)
        for (size_t m : nearest(k, row)) add(k, m);
      for (const auto& [a, b] : seen) group.push_back(make_pair(a, b, PairKind::kInter));
    }
    const bool ascending = r % 2 == 0;
    std::stable_sort(group.begin(), group.end(), [&](const MapPair& p, const MapPair& q) {
      const double xp = OdometryX(g, p.node_i) + OdometryX(g, p.node_j);
      const double xq = OdometryX(g, q.node_i) + OdometryX(g, q.node_j);
      return ascending ? xp < xq : xp > xq;
    });
    for (auto& p : group) g.pairs.push_back(std::move(p));
  }
  return g;
}

Status RegisterCandidatePairs(const Scan& scan, const MappingOptions& options, MapGraph* graph, size_t begin,
                              size_t end, const MappingProgress& progress) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"mapping options: " + why};
  if (begin > end || end > graph->pairs.size()) {
    return Error{"pairs " + std::to_string(begin) + ".." + std::to_string(end) + " outside the " +
                 std::to_string(graph->pairs.size()) + " candidates"};
  }
  const auto started = std::chrono::steady_clock::now();
  MapGraph& g = *graph;
  const size_t count = end - begin;
  const int threads = ThreadCount(options.threads, count);
  FrameLru lru(scan, options, size_t(options.cache_frames));
  ParallelInOrder(count, threads, progress, [&](size_t offset) {
    MapPair& p = g.pairs[begin + offset];
    const Prepared fi = lru.Get(g.node_frame[size_t(p.node_i)]);
    const Prepared fj = lru.Get(g.node_frame[size_t(p.node_j)]);
    if (!fi.frame || !fj.frame) return;
    p.registered = true;
    const KltOptions& klt = p.kind == PairKind::kIntra ? options.intra_klt : options.inter_klt;
    p.klt = RegisterPair(*fi.frame, *fj.frame, p.T_odometry, klt);
    p.e_grad_odometry = GradientError(*fi.frame, *fj.frame, p.T_odometry);
    if (p.kind == PairKind::kInter && !p.klt.success && options.recover) {
      p.recovery_tried = true;
      std::optional<KltResult> recovered = options.recover(*fi.frame, *fj.frame, p.T_odometry);
      if (recovered && recovered->success) {
        p.klt = *recovered;
        p.recovered_by = options.recover_name;
      }
    }
    p.overlap_box = OverlapBox(p.klt.success ? p.klt.T : p.T_odometry, scan.meta.width, scan.meta.height);
    if (!fi.heatmap.empty() && !fj.heatmap.empty()) {
      p.occlusion = PairBeeShare(fi.heatmap, fj.heatmap, p.klt.success ? p.klt.T : p.T_odometry,
                                 options.weights.threshold);
    } else {
      p.occlusion = p.klt.changed_share;
    }
  });
  for (auto& issue : lru.TakeIssues()) g.issues.push_back(std::move(issue));
  g.frames_prepared += lru.prepared();
  g.prepare_seconds += lru.prepare_seconds();
  g.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return Status::Ok();
}

ConsistencyResult MapConsistency(const Scan& scan, const MapGraph& graph, const std::vector<Affine2>& poses,
                                 const MappingOptions& options, const MappingProgress& progress) {
  const auto started = std::chrono::steady_clock::now();
  ConsistencyResult out;
  // The pairs: the graph's registered inter-row pairs, or every inter-row
  // candidate of N_i = consistency_neighbours (the same nodes either way).
  const MapGraph* source = &graph;
  Result<MapGraph> other = Error{""};
  const bool own = options.consistency_neighbours < 0 || options.consistency_neighbours == options.inter_neighbours;
  if (!own) {
    MappingOptions o = options;
    o.inter_neighbours = options.consistency_neighbours;
    other = BuildCandidatePairs(scan, o);
    if (!other.ok() || other->node_frame != graph.node_frame) return out;
    source = &*other;
  }
  std::vector<size_t> inter;
  for (size_t q = 0; q < source->pairs.size(); ++q)
    if (source->pairs[q].kind == PairKind::kInter && (!own || source->pairs[q].registered)) inter.push_back(q);
  if (inter.empty() || poses.size() != graph.node_frame.size()) return out;
  // E needs level 0 only.
  MappingOptions level0 = options;
  level0.preprocess.levels = 1;
  level0.intra_klt.levels = level0.inter_klt.levels = 1;
  FrameLru lru(scan, level0, size_t(options.cache_frames));
  std::vector<double> e(inter.size(), -1);
  ParallelInOrder(inter.size(), ThreadCount(options.threads, inter.size()), progress, [&](size_t q) {
    const MapPair& p = source->pairs[inter[q]];
    const Prepared fi = lru.Get(graph.node_frame[size_t(p.node_i)]);
    const Prepared fj = lru.Get(graph.node_frame[size_t(p.node_j)]);
    if (!fi.frame || !fj.frame) return;
    const Affine2 t = poses[size_t(p.node_i)].Inverse() * poses[size_t(p.node_j)];
    e[q] = GradientError(*fi.frame, *fj.frame, t);
  });
  double sum = 0;
  for (double v : e)
    if (v >= 0) {
      sum += v;
      ++out.pairs;
    }
  if (out.pairs) out.e = sum / double(out.pairs);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return out;
}

}  // namespace combwatch
