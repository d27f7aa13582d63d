// WriteSimScan: renders frames on a pool of threads and writes them in index
// order through ScanWriter. A frame is a pure function of (options, index), so
// the output does not depend on the thread count.
#include <algorithm>
#include <condition_variable>
#include <exception>
#include <mutex>
#include <optional>
#include <thread>
#include <vector>

#include "sim/sim.h"

namespace combwatch::sim {

Status WriteSimScan(const SimOptions& options, const std::filesystem::path& out, int threads,
                    const Progress& progress) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"simulator options: " + why};
  try {
    const SimScan sim(options);
    auto writer = ScanWriter::Create(out, sim.meta());
    if (!writer.ok()) return writer.error();
    for (const PositionSample& p : sim.positions()) {
      Status s = writer->AddPosition(p);
      if (!s.ok()) return s;
    }

    const size_t total = sim.frame_count();
    const size_t workers =
        threads > 0 ? static_cast<size_t>(threads) : std::max<size_t>(1, std::thread::hardware_concurrency());
    // Frames in flight: a bounded window so memory stays at a few frames.
    const size_t window = 2 * workers + 1;
    struct Slot {
      bool ready = false;
      cv::Mat image, heatmap;
    };
    std::vector<Slot> slots(window);
    std::mutex mu;
    std::condition_variable slot_ready, slot_free;
    size_t next = 0, written = 0;
    bool stop = false;
    std::optional<std::string> render_error;

    auto work = [&] {
      for (;;) {
        size_t k;
        {
          std::unique_lock<std::mutex> lock(mu);
          slot_free.wait(lock, [&] { return stop || next >= total || next < written + window; });
          if (stop || next >= total) return;
          k = next++;
        }
        Slot rendered;
        try {
          rendered.image = sim.RenderFrame(k, options.write_heatmaps ? &rendered.heatmap : nullptr);
          rendered.ready = true;
        } catch (const std::exception& e) {
          std::lock_guard<std::mutex> lock(mu);
          if (!render_error) render_error = "rendering frame " + std::to_string(k) + ": " + e.what();
          stop = true;
          slot_ready.notify_all();
          slot_free.notify_all();
          return;
        }
        {
          std::lock_guard<std::mutex> lock(mu);
          slots[k % window] = std::move(rendered);
        }
        slot_ready.notify_all();
      }
    };
    std::vector<std::thread> pool;
    for (size_t i = 0; i < std::min(workers, total); ++i) pool.emplace_back(work);
    auto shut_down = [&] {
      {
        std::lock_guard<std::mutex> lock(mu);
        stop = true;
      }
      slot_free.notify_all();
      for (auto& t : pool) t.join();
      pool.clear();
    };
    // Joins the pool on every way out, exceptions included.
    struct PoolGuard {
      decltype(shut_down)& shut;
      ~PoolGuard() { shut(); }
    } guard{shut_down};

    Status status;
    for (size_t k = 0; k < total && status.ok(); ++k) {
      Slot slot;
      {
        std::unique_lock<std::mutex> lock(mu);
        slot_ready.wait(lock, [&] { return slots[k % window].ready || render_error.has_value(); });
        if (render_error) {
          status = Error{*render_error};
          break;
        }
        slot = std::move(slots[k % window]);
        slots[k % window].ready = false;
      }
      status = writer->AddFrame(static_cast<int>(k), sim.frame_timestamp_ns(k), slot.image, slot.heatmap);
      {
        std::lock_guard<std::mutex> lock(mu);
        written = k + 1;
      }
      slot_free.notify_all();
      if (status.ok() && progress) progress(k + 1, total);
    }
    shut_down();
    if (!status.ok()) return status;

    std::vector<Affine2> truth(total);
    for (size_t k = 0; k < total; ++k) truth[k] = sim.true_pose(k);
    Status s = writer->WriteTruth(truth);
    if (!s.ok()) return s;
    auto done = writer->Finish();
    if (!done.ok()) return done.error();
    return Status::Ok();
  } catch (const std::exception& e) {
    return Error{"writing simulated scan " + out.string() + ": " + e.what()};
  }
}

}  // namespace combwatch::sim
