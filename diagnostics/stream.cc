#include "diagnostics/stream.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <condition_variable>
#include <deque>
#include <mutex>
#include <thread>
#include <unordered_map>
#include <vector>

namespace combwatch {

std::array<double, 2> OdometryPx(const ScanMeta& meta, const std::array<double, 2>& p) {
  const auto& m = meta.mm_to_px;
  return {m[0] * p[0] + m[1] * p[1], m[2] * p[0] + m[3] * p[1]};
}

namespace {

enum class SlotState { kPending, kReady, kFailed, kSkipped };

struct Slot {
  size_t pos = 0;  // order of arrival (position in the recorded frames)
  FrameEntry entry;
  int row = -1;
  std::array<double, 2> odometry_px{0, 0};
  StreamFrame input;  // released once prepared
  SlotState state = SlotState::kPending;
  std::shared_ptr<const PreparedFrame> prepared;
  cv::Mat heatmap;
  std::vector<size_t> waiting;  // pair ids waiting for this slot
};

struct PairJob {
  std::shared_ptr<Slot> a, b;
  int step = 1;
};

}  // namespace

struct DiagnosisStream::Impl {
  ScanMeta meta;
  DiagnoseOptions options;  // preprocess.levels = klt.levels (only the levels the KLT uses)
  StreamOptions stream;
  size_t max_tasks = 0;
  std::chrono::steady_clock::time_point started = std::chrono::steady_clock::now();

  mutable std::mutex mutex;
  std::condition_variable work_cv, space_cv, idle_cv;
  std::deque<std::function<void()>> tasks;  // pair tasks go to the front: they free frames
  size_t running = 0;
  bool stopping = false, finished = false;
  std::vector<std::thread> workers;

  RowTracker rows;
  int window_row = -1;
  std::deque<std::shared_ptr<Slot>> window;  // the current row's last `neighbours` frames
  size_t frames_added = 0;
  std::vector<PairJob> pairs;                // by pair id; a/b reset once measured
  size_t pairs_done = 0, skipped = 0;
  std::vector<std::pair<std::pair<size_t, int>, PairDiagnosis>> results;  // ((pos a, step), pair)
  std::vector<ScanIssue> issues;

  Impl(const ScanMeta& m, const DiagnoseOptions& o, StreamOptions s)
      : meta(m), options(o), stream(std::move(s)), rows(o.row_change_fraction, m.height) {
    options.preprocess.levels = options.klt.levels;
  }

  void Worker() {
    std::unique_lock<std::mutex> lock(mutex);
    for (;;) {
      work_cv.wait(lock, [&] { return stopping || !tasks.empty(); });
      if (tasks.empty()) return;
      auto task = std::move(tasks.front());
      tasks.pop_front();
      ++running;
      lock.unlock();
      task();
      lock.lock();
      --running;
      space_cv.notify_all();
      if (tasks.empty() && running == 0) idle_cv.notify_all();
    }
  }

  // Called with the lock held.
  void Push(std::function<void()> task, bool front) {
    if (front) tasks.push_front(std::move(task));
    else tasks.push_back(std::move(task));
    work_cv.notify_one();
  }

  void Issue(const Slot& s, const std::string& message) {
    issues.push_back({"frames/" + s.entry.file, 0, message});
  }

  // Decode, heatmap, weights and pyramid for one frame (worker thread).
  void Prepare(const std::shared_ptr<Slot>& s) {
    std::string failure, heat_failure;
    std::shared_ptr<const PreparedFrame> prepared;
    cv::Mat heatmap;
    Result<cv::Mat> image = s->input.image ? s->input.image() : Result<cv::Mat>(Error{"no image"});
    if (!image.ok()) {
      failure = image.error().message;
    } else {
      cv::Mat weight;
      if (s->input.heatmap) {
        Result<cv::Mat> heat = s->input.heatmap(*image);
        if (heat.ok()) {
          heatmap = *heat;
          if (!heatmap.empty() && options.weights.scheme != WeightScheme::kNone) {
            weight = BeeWeightFromHeatmap(heatmap, options.weights);
          }
        } else {
          heat_failure = "heatmap: " + heat.error().message;
        }
      }
      Result<PreparedFrame> p = PrepareFrame(*image, weight, options.preprocess);
      if (p.ok()) prepared = std::make_shared<const PreparedFrame>(std::move(p).value());
      else failure = p.error().message;
    }
    std::lock_guard<std::mutex> lock(mutex);
    s->input = {};  // the decoded image goes now; the pyramid stays
    if (!heat_failure.empty()) Issue(*s, heat_failure);
    if (!failure.empty()) {
      Issue(*s, failure);
      s->state = SlotState::kFailed;
      for (size_t id : s->waiting) DropPair(id);
    } else {
      s->prepared = std::move(prepared);
      s->heatmap = heatmap;
      s->state = SlotState::kReady;
      for (size_t id : s->waiting) MaybeSubmit(id);
    }
    s->waiting.clear();
  }

  void DropPair(size_t id) {
    pairs[id].a.reset();
    pairs[id].b.reset();
  }

  // With the lock held: submits pair `id` once both frames are ready.
  void MaybeSubmit(size_t id) {
    PairJob& job = pairs[id];
    if (!job.a || !job.b) return;
    if (job.a->state == SlotState::kFailed || job.b->state == SlotState::kFailed) return DropPair(id);
    if (job.a->state != SlotState::kReady || job.b->state != SlotState::kReady) return;
    PairJob copy = job;
    DropPair(id);
    Push([this, copy] { Measure(copy); }, /*front=*/true);
  }

  void Measure(const PairJob& job) {
    const Slot& a = *job.a;
    const Slot& b = *job.b;
    PairDiagnosis d;
    d.i = a.entry.index;
    d.j = b.entry.index;
    d.step = job.step;
    d.row = a.row;
    d.direction = 1;  // set from the recorded scan's rows in Finish
    d.T_odometry = Affine2::Translation(b.odometry_px[0] - a.odometry_px[0], b.odometry_px[1] - a.odometry_px[1]);
    const auto t0 = std::chrono::steady_clock::now();
    // The KLT's template is its second frame. Skip pairs (even steps) use the
    // first one instead, so the three pairs of a triangle (i, j, k) have three
    // different templates (j, k, i) and no two share a template's bias.
    if (job.step % 2 == 0) {
      d.klt = RegisterPair(*b.prepared, *a.prepared, d.T_odometry.Inverse(), options.klt);
      d.klt.T = d.klt.T.Inverse();
    } else {
      d.klt = RegisterPair(*a.prepared, *b.prepared, d.T_odometry, options.klt);
    }
    d.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    d.criterion = d.klt.success;
    d.correction_px = {d.klt.T.tx - d.T_odometry.tx, d.klt.T.ty - d.T_odometry.ty};
    d.affine_deviation = d.klt.T.AffineDeviation();
    d.parts = Decompose(d.klt.T);
    if (!a.heatmap.empty() && !b.heatmap.empty()) {
      d.occlusion = PairBeeShare(a.heatmap, b.heatmap, d.klt.T, options.weights.threshold);
      d.occlusion_from_heatmap = true;
    } else {
      d.occlusion = d.klt.changed_share;
    }
    if (stream.on_pair) stream.on_pair(d);
    std::lock_guard<std::mutex> lock(mutex);
    results.push_back({{a.pos, job.step}, std::move(d)});
    ++pairs_done;
  }

  bool Full() const { return tasks.size() + running >= max_tasks; }
};

DiagnosisStream::DiagnosisStream(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

Result<std::unique_ptr<DiagnosisStream>> DiagnosisStream::Create(const ScanMeta& meta, const DiagnoseOptions& options,
                                                                 StreamOptions stream) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"diagnose options: " + why};
  if (meta.height <= 0 || meta.width <= 0) return Error{"scan meta: image size must be positive"};
  auto impl = std::make_unique<Impl>(meta, options, std::move(stream));
  int threads = options.threads > 0 ? options.threads : int(std::max(1u, std::thread::hardware_concurrency()));
  impl->max_tasks = impl->stream.max_tasks > 0 ? impl->stream.max_tasks
                                               : size_t(4 * threads + 2 * options.neighbours + 4);
  Impl* raw = impl.get();
  for (int t = 0; t < threads; ++t) impl->workers.emplace_back([raw] { raw->Worker(); });
  return std::unique_ptr<DiagnosisStream>(new DiagnosisStream(std::move(impl)));
}

DiagnosisStream::~DiagnosisStream() {
  {
    std::lock_guard<std::mutex> lock(impl_->mutex);
    impl_->stopping = true;
    impl_->tasks.clear();  // queued work is abandoned; running tasks finish
  }
  impl_->work_cv.notify_all();
  for (auto& t : impl_->workers) t.join();
}

void DiagnosisStream::AddFrame(StreamFrame frame) {
  Impl& m = *impl_;
  std::unique_lock<std::mutex> lock(m.mutex);
  if (m.finished) return;
  auto slot = std::make_shared<Slot>();
  slot->pos = m.frames_added++;
  slot->entry = frame.entry;
  if (!frame.position_mm) return;  // not registered; Finish reports it from the recorded scan
  slot->odometry_px = OdometryPx(m.meta, *frame.position_mm);
  slot->row = m.rows.Add(slot->odometry_px);
  if (slot->row != m.window_row) {
    m.window.clear();
    m.window_row = slot->row;
  }
  bool skip = false;
  if (m.Full()) {
    if (m.stream.block_when_full) m.space_cv.wait(lock, [&] { return !m.Full(); });
    else skip = true;
  }
  // Pairs with the previous frames of the row, nearest first.
  for (size_t n = 1; n <= m.window.size(); ++n) {
    const std::shared_ptr<Slot>& prev = m.window[m.window.size() - n];
    if (skip || prev->state == SlotState::kSkipped) {
      ++m.skipped;
      continue;
    }
    if (prev->state == SlotState::kFailed) continue;
    const size_t id = m.pairs.size();
    m.pairs.push_back({prev, slot, int(n)});
    if (prev->state == SlotState::kPending) prev->waiting.push_back(id);
    slot->waiting.push_back(id);
  }
  if (skip) {
    slot->state = SlotState::kSkipped;
  } else {
    slot->input = std::move(frame);
    m.Push([&m, slot] { m.Prepare(slot); }, /*front=*/false);
  }
  m.window.push_back(slot);
  while (m.window.size() > size_t(m.options.neighbours)) m.window.pop_front();
}

Result<Diagnosis> DiagnosisStream::Finish(const Scan& scan, const DiagnoseProgress& progress) {
  Impl& m = *impl_;
  {
    std::unique_lock<std::mutex> lock(m.mutex);
    m.finished = true;
    m.window.clear();
    size_t last_reported = size_t(-1);
    while (!(m.tasks.empty() && m.running == 0)) {
      if (progress && m.pairs_done != last_reported) {
        last_reported = m.pairs_done;
        const size_t done = m.pairs_done, total = m.pairs.size();
        lock.unlock();
        progress(done, total);
        lock.lock();
        continue;
      }
      m.idle_cv.wait_for(lock, std::chrono::milliseconds(100));
    }
  }
  if (progress) progress(m.pairs.size(), m.pairs.size());

  Diagnosis out;
  out.scan_id = scan.meta.scan_id;
  out.robot = scan.meta.robot;
  out.side = scan.meta.side;
  out.heatmap_source = m.stream.heatmap_source;
  out.issues = scan.issues;
  const RowAssignment rows = AssignRows(scan, m.options.row_change_fraction);
  std::unordered_map<int, size_t> position_of;
  for (size_t k = 0; k < scan.frames.size(); ++k) {
    position_of[scan.frames[k].index] = k;
    if (rows.row_of[k] < 0) {
      out.issues.push_back({"frames.csv", 0,
                            "frame " + std::to_string(scan.frames[k].index) + " has no position: not registered"});
    }
  }
  std::sort(m.results.begin(), m.results.end(), [](const auto& x, const auto& y) { return x.first < y.first; });
  for (auto& [key, d] : m.results) {
    // Rows and directions as the recorded scan gives them (a row's direction
    // is only known once it has two frames).
    const auto it = position_of.find(d.i);
    if (it == position_of.end() || rows.row_of[it->second] < 0) continue;
    d.row = rows.row_of[it->second];
    d.direction = rows.row_direction[size_t(d.row)];
    out.pairs.push_back(std::move(d));
  }
  m.results.clear();
  for (auto& issue : m.issues) out.issues.push_back(std::move(issue));
  m.issues.clear();
  ApplyRowConsistency(scan, rows, m.options, out.pairs);
  out.summary = Summarise(scan, rows, out.pairs, m.options);
  out.summary.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - m.started).count();
  return out;
}

size_t DiagnosisStream::frames_added() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->frames_added;
}
size_t DiagnosisStream::pairs_done() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->pairs_done;
}
size_t DiagnosisStream::pairs_planned() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->pairs.size();
}
size_t DiagnosisStream::skipped_pairs() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->skipped;
}
size_t DiagnosisStream::queued_tasks() const {
  std::lock_guard<std::mutex> lock(impl_->mutex);
  return impl_->tasks.size() + impl_->running;
}

}  // namespace combwatch
