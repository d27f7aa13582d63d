#include "core/mapping/map_graph.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <future>
#include <functional>
#include <memory>
#include <mutex>
#include <set>
#include <thread>
#include <unordered_map>

#include <opencv2/imgproc.hpp>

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
  if (consistency_level < 0 || consistency_level > 3) { *error = "consistency_level must be in 0..3"; return false; }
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

int ThreadCount(int requested, size_t jobs) {
  int threads = requested > 0 ? requested : int(std::max(1u, std::thread::hardware_concurrency()));
  return std::max(1, std::min<int>(threads, int(std::max<size_t>(jobs, 1))));
}

// Runs body(q) for q in [0, count) on `threads` threads, in order of q (so
// the cache sees the plan), reporting progress.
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

// The prepared frames of a planned sequence of pair registrations, shared
// by the workers. The plan is known in advance (step t needs two frames), so
// the cache keeps a frame from its first use to its last and then drops it,
// and when it is full it evicts the frame needed again furthest in the
// future (Belady's rule, the fewest re-preparations for the plan). A frame
// being prepared by one thread is waited for by the others (one preparation
// per miss); an evicted frame stays alive while a worker holds it.
class FrameCache {
 public:
  // shrink: frames (and their weights) are halved that many times first.
  FrameCache(const Scan& scan, const MappingOptions& options, size_t capacity,
             const std::vector<std::array<size_t, 2>>& steps, int shrink = 0)
      : scan_(scan), options_(options), capacity_(capacity), shrink_(shrink) {
    for (size_t t = 0; t < steps.size(); ++t)
      for (size_t k : steps[t]) {
        Plan& plan = plans_[k];
        if (plan.uses.empty() || plan.uses.back() != t) plan.uses.push_back(t);
        ++plan.holds;
      }
  }

  // Frame k for step t (every step acquires its frames once, then releases them).
  Prepared Acquire(size_t k) {
    std::shared_future<Prepared> future;
    std::promise<Prepared> promise;
    bool load = false;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      Plan& plan = plans_[k];
      if (plan.acquired < plan.uses.size()) ++plan.acquired;
      auto it = entries_.find(k);
      if (it != entries_.end()) {
        future = it->second;
      } else {
        future = promise.get_future().share();
        entries_[k] = future;
        load = true;
        while (entries_.size() > capacity_) Evict(k);
      }
    }
    if (load) promise.set_value(Load(k));
    return future.get();
  }

  // A step is done with frame k: after its last use the frame is dropped.
  void Release(size_t k) {
    std::lock_guard<std::mutex> lock(mutex_);
    Plan& plan = plans_[k];
    if (plan.holds > 0 && --plan.holds == 0) entries_.erase(k);
  }

  std::vector<ScanIssue> TakeIssues() {
    std::lock_guard<std::mutex> lock(mutex_);
    return std::move(issues_);
  }
  size_t prepared() const { return prepared_; }
  double prepare_seconds() const { return prepare_ns_ * 1e-9; }

 private:
  struct Plan {
    std::vector<size_t> uses;  // steps that need the frame, ascending
    size_t acquired = 0;       // uses acquired so far: uses[acquired] is the next
    size_t holds = 0;          // acquisitions not yet released
  };

  // Drops the entry (other than `keep`) whose next use is furthest away.
  void Evict(size_t keep) {
    auto victim = entries_.end();
    size_t furthest = 0;
    for (auto it = entries_.begin(); it != entries_.end(); ++it) {
      if (it->first == keep) continue;
      const Plan& plan = plans_[it->first];
      const size_t next = plan.acquired < plan.uses.size() ? plan.uses[plan.acquired] : SIZE_MAX;
      if (victim == entries_.end() || next > furthest) {
        victim = it;
        furthest = next;
      }
    }
    if (victim != entries_.end()) entries_.erase(victim);
  }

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
    cv::Mat pixels = *image;
    PreprocessOptions preprocess = options_.preprocess;
    for (int l = 0; l < shrink_; ++l) {
      cv::Mat half;
      cv::pyrDown(pixels, half);
      pixels = half;
      if (!weight.empty()) {
        cv::pyrDown(weight, half);
        weight = half;
      }
      preprocess.local_sigma_px = std::max(2.0, preprocess.local_sigma_px / 2);
    }
    Result<PreparedFrame> prepared = PrepareFrame(pixels, weight, preprocess);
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
  const int shrink_;
  std::mutex mutex_;
  std::unordered_map<size_t, Plan> plans_;
  std::unordered_map<size_t, std::shared_future<Prepared>> entries_;
  std::vector<ScanIssue> issues_;
  std::set<size_t> reported_;
  std::atomic<size_t> prepared_{0};
  std::atomic<int64_t> prepare_ns_{0};
};

// Frames held at once when `order` is registered with every frame kept from
// its first use to its last: the cache that prepares each frame once.
size_t PeakLiveFrames(const MapGraph& g, const std::vector<size_t>& order) {
  std::unordered_map<int, std::pair<size_t, size_t>> span;  // node -> first, last step
  for (size_t t = 0; t < order.size(); ++t)
    for (int node : {g.pairs[order[t]].node_i, g.pairs[order[t]].node_j}) {
      auto [it, added] = span.try_emplace(node, t, t);
      if (!added) it->second.second = t;
    }
  std::vector<int> delta(order.size() + 1, 0);
  for (const auto& [node, range] : span) {
    ++delta[range.first];
    --delta[range.second + 1];
  }
  size_t peak = 0;
  long live = 0;
  for (int d : delta) peak = std::max(peak, size_t(live += d));
  return peak;
}

// The order in which `pairs` (indices into g.pairs, in candidate order) are
// registered. Rows joined by inter-row pairs form a band; a frame is needed
// only within its band. Per band, of two orders the one that keeps fewer
// frames alive at once: the candidate order (row by row, each row with the
// inter-row pairs to the row before, so a row's frames wait a whole row for
// their pairs with the next), or column by column across the band's rows
// (each frame waits for as many rows as the band has). Long rows in a band of
// few rows go column-wise, many rows of a few frames row-wise.
std::vector<size_t> SchedulePairs(const MapGraph& g, const std::vector<size_t>& pairs) {
  const auto row_of_node = [&](int node) { return g.rows.row_of[g.node_frame[size_t(node)]]; };
  std::vector<int> parent(g.rows.rows.size());
  for (size_t r = 0; r < parent.size(); ++r) parent[r] = int(r);
  std::function<int(int)> find = [&](int r) {
    return parent[size_t(r)] == r ? r : parent[size_t(r)] = find(parent[size_t(r)]);
  };
  for (size_t q : pairs) {
    const MapPair& p = g.pairs[q];
    const int a = find(row_of_node(p.node_i)), b = find(row_of_node(p.node_j));
    if (a != b) parent[size_t(std::max(a, b))] = std::min(a, b);
  }
  std::vector<int> band_order;  // bands in order of first appearance
  std::unordered_map<int, std::vector<size_t>> bands;
  for (size_t q : pairs) {
    const int band = find(row_of_node(g.pairs[q].node_i));
    auto [it, added] = bands.try_emplace(band);
    if (added) band_order.push_back(band);
    it->second.push_back(q);
  }
  std::vector<size_t> order;
  order.reserve(pairs.size());
  for (int band : band_order) {
    const std::vector<size_t>& by_row = bands[band];
    std::vector<size_t> by_column = by_row;
    std::stable_sort(by_column.begin(), by_column.end(), [&](size_t p, size_t q) {
      const MapPair& a = g.pairs[p];
      const MapPair& b = g.pairs[q];
      return OdometryX(g, a.node_i) + OdometryX(g, a.node_j) < OdometryX(g, b.node_i) + OdometryX(g, b.node_j);
    });
    const std::vector<size_t>& best = PeakLiveFrames(g, by_column) < PeakLiveFrames(g, by_row) ? by_column : by_row;
    order.insert(order.end(), best.begin(), best.end());
  }
  return order;
}

struct FrameCacheStats {
  std::vector<ScanIssue> issues;  // frames that did not load
  size_t prepared = 0;
  double prepare_seconds = 0;
  size_t planned_peak = 0;        // PeakLiveFrames of the order
};

// Runs body(q, fi, fj) for the pairs `pairs` (indices into g.pairs) in the
// order SchedulePairs plans, on options.threads threads through one
// FrameCache of options.cache_frames frames; a pair whose frames did not
// both load is skipped.
template <typename Body>
FrameCacheStats ForEachScheduledPair(const Scan& scan, const MapGraph& g, const MappingOptions& options,
                                     const std::vector<size_t>& pairs, const MappingProgress& progress, Body body,
                                     int shrink = 0) {
  const std::vector<size_t> order = SchedulePairs(g, pairs);
  std::vector<std::array<size_t, 2>> steps(order.size());
  for (size_t t = 0; t < order.size(); ++t) {
    const MapPair& p = g.pairs[order[t]];
    steps[t] = {g.node_frame[size_t(p.node_i)], g.node_frame[size_t(p.node_j)]};
  }
  FrameCache cache(scan, options, size_t(options.cache_frames), steps, shrink);
  ParallelInOrder(order.size(), ThreadCount(options.threads, order.size()), progress, [&](size_t t) {
    const Prepared fi = cache.Acquire(steps[t][0]);
    const Prepared fj = cache.Acquire(steps[t][1]);
    if (fi.frame && fj.frame) body(order[t], fi, fj);
    cache.Release(steps[t][0]);
    cache.Release(steps[t][1]);
  });
  return {cache.TakeIssues(), cache.prepared(), cache.prepare_seconds(), PeakLiveFrames(g, order)};
}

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
  std::vector<size_t> range(count);
  for (size_t k = 0; k < count; ++k) range[k] = begin + k;
  FrameCacheStats stats = ForEachScheduledPair(scan, g, options, range, progress,
                                               [&](size_t q, const Prepared& fi, const Prepared& fj) {
    MapPair& p = g.pairs[q];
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
  for (auto& issue : stats.issues) g.issues.push_back(std::move(issue));
  g.frames_prepared += stats.prepared;
  g.prepare_seconds += stats.prepare_seconds;
  g.planned_peak_frames = std::max(g.planned_peak_frames, stats.planned_peak);
  g.seconds += std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return Status::Ok();
}

size_t PlannedPeakFrames(const MapGraph& graph, size_t begin, size_t end) {
  std::vector<size_t> range;
  for (size_t q = begin; q < std::min(end, graph.pairs.size()); ++q) range.push_back(q);
  return PeakLiveFrames(graph, SchedulePairs(graph, range));
}

ConsistencyResult MapConsistency(const Scan& scan, const MapGraph& graph, const std::vector<Affine2>& poses,
                                 const MappingOptions& options, const MappingProgress& progress,
                                 const std::vector<Affine2>* baseline) {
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
  if (baseline && baseline->size() != poses.size()) baseline = nullptr;
  // E needs one pyramid level: the frames prepared at consistency_level's
  // resolution (FrameCache halves them first).
  MappingOptions one_level = options;
  one_level.preprocess.levels = 1;
  one_level.intra_klt.levels = one_level.inter_klt.levels = 1;
  std::vector<double> e(source->pairs.size(), -1), e_baseline(source->pairs.size(), -1);
  const int level = options.consistency_level;
  // Level-l pixels are level-0 pixels / 2^l about the pixel-centre origin
  // (preprocess.h), so the affine keeps its linear part.
  const double s = 1.0 / double(1 << level);
  ForEachScheduledPair(
      scan, *source, one_level, inter, progress,
      [&](size_t q, const Prepared& fi, const Prepared& fj) {
        const MapPair& p = source->pairs[q];
        auto at_level = [&](const std::vector<Affine2>& set) {
          Affine2 t = set[size_t(p.node_i)].Inverse() * set[size_t(p.node_j)];
          t.tx *= s;
          t.ty *= s;
          return GradientError(*fi.frame, *fj.frame, t);
        };
        e[q] = at_level(poses);
        if (baseline) e_baseline[q] = at_level(*baseline);
      },
      level);
  out.level = level;
  double sum = 0, sum_baseline = 0;
  for (size_t q = 0; q < e.size(); ++q)
    if (e[q] >= 0) {
      sum += e[q];
      sum_baseline += e_baseline[q];
      ++out.pairs;
    }
  if (out.pairs) out.e = sum / double(out.pairs);
  if (out.pairs && baseline) out.e_baseline = sum_baseline / double(out.pairs);
  out.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  return out;
}

}  // namespace combwatch
