// replay_bench: plays recorded scans through the replay driver the way the
// daemon consumes it (camera on one thread, positions polled on its fd on
// another) and prints what it took: wall time, frames/s, reports, peak RSS.
//
//   replay_bench [--speed S] SCAN_DIR [SCAN_DIR...]
//
// speed 0 (default) = as fast as possible; S > 0 = recorded time / S.
// A measurement, not a test: nothing is asserted.
#include <poll.h>
#include <sys/resource.h>

#include <atomic>
#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <string>
#include <thread>

#include "drivers/replay/replay.h"

int main(int argc, char** argv) {
  using combwatch::drivers::Replay;
  using combwatch::drivers::ReplayOptions;
  ReplayOptions options;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--speed" && i + 1 < argc) {
      options.speed = std::atof(argv[++i]);
    } else if (a == "--help" || a == "-h") {
      std::printf("usage: replay_bench [--speed S] SCAN_DIR [SCAN_DIR...]\n");
      return 0;
    } else {
      options.scan_dirs.emplace_back(a);
    }
  }
  const auto t_load = std::chrono::steady_clock::now();
  auto replay = Replay::Create(options);
  if (!replay.ok()) {
    std::fprintf(stderr, "replay_bench: %s\n", replay.error().message.c_str());
    return 1;
  }
  for (const auto& issue : (*replay)->Issues()) std::fprintf(stderr, "replay_bench: %s\n", issue.c_str());
  auto camera = (*replay)->Camera();
  auto positions = (*replay)->Positions();
  if (!camera->Open().ok() || !positions->Open().ok()) return 1;
  const auto t0 = std::chrono::steady_clock::now();
  std::atomic<int64_t> reports{0}, lines{0}, starts{0};
  std::thread reader([&] {
    while (!positions->Exhausted()) {
      pollfd p{positions->Fd(), POLLIN, 0};
      ::poll(&p, 1, 100);
      combwatch::drivers::PositionBatch batch;
      if (!positions->Read(&batch).ok()) return;
      reports += static_cast<int64_t>(batch.reports.size());
      lines += static_cast<int64_t>(batch.candump_lines.size());
      for (const auto& e : batch.control) starts += e.kind == combwatch::drivers::ScanControlEvent::Kind::kStart;
    }
  });
  int64_t frames = 0, bytes = 0;
  while (!camera->Exhausted()) {
    auto r = camera->Grab(200);
    if (!r.ok()) {
      camera->Close();
      (void)camera->Open();
      continue;
    }
    if (r->has_value()) {
      ++frames;
      bytes += static_cast<int64_t>((*r)->image.total() * (*r)->image.elemSize());
    }
  }
  reader.join();
  const double load_s = std::chrono::duration<double>(t0 - t_load).count();
  const double s = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  rusage ru{};
  ::getrusage(RUSAGE_SELF, &ru);
  std::printf("scans %lld  frames %lld  reports %lld  can.log lines %lld  unreadable %lld\n",
              static_cast<long long>(starts.load()), static_cast<long long>(frames),
              static_cast<long long>(reports.load()), static_cast<long long>(lines.load()),
              static_cast<long long>((*replay)->Stats().frames_unreadable));
  std::printf("load %.2f s  replay %.2f s  %.1f frames/s  %.1f MB/s decoded  peak RSS %.1f MB  (speed %g)\n", load_s, s,
              frames / s, bytes / s / 1e6, ru.ru_maxrss / 1024.0, options.speed);
  return 0;
}
