#include "drivers/replay/replay.h"

#include <gtest/gtest.h>
#include <poll.h>

#include <atomic>
#include <chrono>
#include <fstream>
#include <mutex>
#include <thread>

#include "core/scan/can.h"
#include "tests/tests_common.h"

namespace combwatch::drivers {
namespace {
namespace fs = std::filesystem;

constexpr int64_t kMs = 1000000;

struct ScanSpec {
  std::string id = "replay-a";
  int frames = 6;
  int64_t t0_ns = 1700000000000000000LL;
  int64_t frame_period_ns = 100 * kMs;
  int64_t report_period_ns = 40 * kMs;
  bool heatmaps = false;
  bool can_log = false;
};

// A tiny recorded scan: 32x24 frames whose first pixel is the frame index,
// reports every report_period_ns covering the frames with a margin.
fs::path WriteScan(const fs::path& root, const ScanSpec& spec) {
  ScanMeta meta;
  meta.scan_id = spec.id;
  meta.robot = "r1";
  meta.side = "B";
  meta.width = 32;
  meta.height = 24;
  auto writer = ScanWriter::Create(root / spec.id, meta);
  EXPECT_TRUE(writer.ok()) << (writer.ok() ? "" : writer.error().message);
  const int64_t end = spec.t0_ns + spec.frames * spec.frame_period_ns + 50 * kMs;
  for (int64_t t = spec.t0_ns; t <= end; t += spec.report_period_ns) {
    const double x = static_cast<double>(t - spec.t0_ns) / kMs;
    EXPECT_TRUE(writer->AddPosition({t, x, 2.0}).ok());
    if (spec.can_log) {
      CanFrame f;
      f.timestamp_ns = t;
      f.id = 0x310;
      f.len = 8;
      f.data[0] = static_cast<uint8_t>(t / kMs);
      EXPECT_TRUE(writer->AddCanLogLine(FormatCandumpLine(f)).ok());
    }
  }
  for (int k = 0; k < spec.frames; ++k) {
    cv::Mat image(24, 32, CV_8UC1, cv::Scalar(100));
    image.at<uint8_t>(0, 0) = static_cast<uint8_t>(k);
    cv::Mat heatmap;
    if (spec.heatmaps) heatmap = cv::Mat(24, 32, CV_8UC1, cv::Scalar(200));
    EXPECT_TRUE(writer->AddFrame(k, spec.t0_ns + 20 * kMs + k * spec.frame_period_ns, image, heatmap).ok());
  }
  auto done = writer->Finish();
  EXPECT_TRUE(done.ok());
  return root / spec.id;
}

// What a consumer saw, in the order it saw it.
struct Seen {
  std::mutex mu;
  std::vector<std::string> log;  // "start a", "stop a", "frame a 3"
  std::vector<PositionReport> reports;
  std::vector<ScanControlEvent> control;
  std::vector<std::string> candump;
  std::vector<CanErrorEvent> can_errors;
  std::vector<CameraFrame> frames;
  std::vector<std::string> violations;
};

// Drives the two faces on two threads, the positions through the fd as the
// daemon's poll loop would, checking the ordering contract at every frame.
void RunThreaded(Replay& replay, Seen* seen, int max_seconds = 20) {
  auto camera = replay.Camera();
  auto positions = replay.Positions();
  ASSERT_TRUE(camera->Open().ok());
  ASSERT_TRUE(positions->Open().ok());
  ASSERT_GE(positions->Fd(), 0);
  std::atomic<bool> stop{false};
  std::thread reader([&] {
    while (!stop && !positions->Exhausted()) {
      pollfd p{positions->Fd(), POLLIN, 0};
      ::poll(&p, 1, 100);
      // Read under the log's lock: what Read delivered is logged before the
      // camera thread (which may be released by it) can log its frame.
      std::lock_guard<std::mutex> lock(seen->mu);
      PositionBatch batch;
      ASSERT_TRUE(positions->Read(&batch).ok());
      for (const auto& e : batch.control) {
        if (e.kind == ScanControlEvent::Kind::kStart) {
          seen->log.push_back("start " + (e.meta ? e.meta->scan_id : std::string("?")));
        } else {
          seen->log.push_back("stop");
        }
        seen->control.push_back(e);
      }
      for (const auto& r : batch.reports) seen->reports.push_back(r);
      for (auto& l : batch.candump_lines) seen->candump.push_back(l);
      for (const auto& e : batch.can_errors) seen->can_errors.push_back(e);
    }
  });
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(max_seconds);
  while (!camera->Exhausted() && std::chrono::steady_clock::now() < give_up) {
    auto r = camera->Grab(50);
    if (!r.ok()) {  // an injected disconnect: reopen, as the daemon does
      std::lock_guard<std::mutex> lock(seen->mu);
      seen->log.push_back("error");
      camera->Close();
      EXPECT_TRUE(camera->Open().ok());
      continue;
    }
    if (!r->has_value()) continue;
    std::lock_guard<std::mutex> lock(seen->mu);
    const CameraFrame& f = **r;
    // The contract: a report at or after the frame has been delivered.
    bool bracketed = false;
    for (const auto& rep : seen->reports) bracketed |= rep.timestamp_ns >= f.timestamp_ns;
    if (!bracketed) seen->violations.push_back("frame " + std::to_string(f.frame_id) + " before its reports");
    if (seen->log.empty() || seen->log.back() == "stop")
      seen->violations.push_back("frame " + std::to_string(f.frame_id) + " outside a scan");
    seen->log.push_back("frame " + std::to_string(f.frame_id));
    seen->frames.push_back(f);
  }
  // Give the reader the final stop.
  while (!positions->Exhausted() && std::chrono::steady_clock::now() < give_up)
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  stop = true;
  reader.join();
}

TEST(Replay, TwoScansFastKeepFramesInsideTheirScanAfterTheirReports) {
  const fs::path root = testing::TempDir("replay-two");
  ScanSpec a;
  ScanSpec b;
  b.id = "replay-b";
  b.frames = 4;
  b.t0_ns = a.t0_ns + 3600LL * 1000 * kMs;  // an hour later: no waiting in fast mode
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, a), WriteScan(root, b)};
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok()) << replay.error().message;
  Seen seen;
  RunThreaded(**replay, &seen);
  EXPECT_TRUE(seen.violations.empty()) << seen.violations.front();
  ASSERT_EQ(seen.frames.size(), 10u);
  for (size_t k = 0; k < seen.frames.size(); ++k) {
    EXPECT_EQ(seen.frames[k].frame_id, k);
    EXPECT_EQ(seen.frames[k].image.at<uint8_t>(0, 0), k < 6 ? k : k - 6);
    EXPECT_TRUE(seen.frames[k].heatmap.empty());
  }
  EXPECT_EQ(seen.frames[0].timestamp_ns, a.t0_ns + 20 * kMs);
  EXPECT_EQ(seen.frames[6].timestamp_ns, b.t0_ns + 20 * kMs);
  // start a, 6 frames, stop, start b, 4 frames, stop.
  ASSERT_EQ(seen.log.size(), 14u);
  EXPECT_EQ(seen.log[0], "start replay-a");
  EXPECT_EQ(seen.log[7], "stop");
  EXPECT_EQ(seen.log[8], "start replay-b");
  EXPECT_EQ(seen.log[13], "stop");
  ASSERT_EQ(seen.control.size(), 4u);
  ASSERT_TRUE(seen.control[0].meta.has_value());
  EXPECT_EQ(seen.control[0].meta->robot, "r1");
  EXPECT_EQ(seen.control[0].meta->side, "B");
  EXPECT_EQ(seen.control[0].timestamp_ns, a.t0_ns);
  EXPECT_FALSE(seen.control[1].meta.has_value());
  EXPECT_GE(seen.control[1].timestamp_ns, seen.frames[5].timestamp_ns);
  const auto& scans = (*replay)->Scans();
  EXPECT_EQ(seen.reports.size(), scans[0].positions.size() + scans[1].positions.size());
  EXPECT_EQ((*replay)->Stats().scans, 2);
}

TEST(Replay, SingleThreadedAlternationNeverDeadlocks) {
  // A consumer that Grabs with a zero timeout and Reads in turn (one loop).
  const fs::path root = testing::TempDir("replay-alt");
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, ScanSpec{})};
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  auto camera = (*replay)->Camera();
  auto positions = (*replay)->Positions();
  ASSERT_TRUE(camera->Open().ok());
  int frames = 0, stops = 0;
  for (int i = 0; i < 1000 && !(camera->Exhausted() && positions->Exhausted()); ++i) {
    auto r = camera->Grab(0);
    ASSERT_TRUE(r.ok());
    if (r->has_value()) ++frames;
    PositionBatch batch;
    ASSERT_TRUE(positions->Read(&batch).ok());
    for (const auto& e : batch.control) stops += e.kind == ScanControlEvent::Kind::kStop;
    if (stops) {
      EXPECT_EQ(frames, 6);
    }
  }
  EXPECT_EQ(frames, 6);
  EXPECT_EQ(stops, 1);
  EXPECT_TRUE(camera->Exhausted());
  EXPECT_TRUE(positions->Exhausted());
}

TEST(Replay, ReadsAreBoundedAndTheFdStaysReadableForTheRest) {
  const fs::path root = testing::TempDir("replay-bounded");
  ScanSpec spec;
  spec.can_log = true;
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, spec)};
  options.max_items_per_read = 3;
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  auto positions = (*replay)->Positions();
  const size_t total = (*replay)->Scans()[0].positions.size();
  size_t reports = 0, lines = 0;
  for (int i = 0; i < 100 && (reports < total || lines < total); ++i) {
    pollfd p{positions->Fd(), POLLIN, 0};
    ASSERT_EQ(::poll(&p, 1, 1000), 1) << "fd not readable with " << reports << " of " << total << " delivered";
    PositionBatch batch;
    ASSERT_TRUE(positions->Read(&batch).ok());
    EXPECT_LE(batch.reports.size(), 3u);
    EXPECT_LE(batch.candump_lines.size(), 3u);
    reports += batch.reports.size();
    lines += batch.candump_lines.size();
  }
  EXPECT_EQ(reports, total);
  EXPECT_EQ(lines, total);
}

TEST(Replay, HeatmapsAndCanLogLinesAreReplayed) {
  const fs::path root = testing::TempDir("replay-extras");
  ScanSpec spec;
  spec.heatmaps = true;
  spec.can_log = true;
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, spec)};
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  Seen seen;
  RunThreaded(**replay, &seen);
  ASSERT_EQ(seen.frames.size(), 6u);
  for (const auto& f : seen.frames) {
    ASSERT_FALSE(f.heatmap.empty());
    EXPECT_EQ(f.heatmap.at<uint8_t>(5, 5), 200);
  }
  ASSERT_EQ(seen.candump.size(), seen.reports.size());
  auto first = ParseCandumpLine(seen.candump.front());
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->timestamp_ns, seen.reports.front().timestamp_ns);
}

TEST(Replay, UnreadableFrameIsCountedAndSkipped) {
  const fs::path root = testing::TempDir("replay-bad");
  const fs::path dir = WriteScan(root, ScanSpec{});
  std::ofstream(dir / "frames" / "frame_000002.png", std::ios::trunc) << "not a png";
  ReplayOptions options;
  options.scan_dirs = {dir};
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  Seen seen;
  RunThreaded(**replay, &seen);
  ASSERT_EQ(seen.frames.size(), 5u);
  EXPECT_EQ(seen.frames[2].frame_id, 3u);
  EXPECT_EQ((*replay)->Stats().frames_unreadable, 1);
  auto camera_stats = (*replay)->Stats();
  EXPECT_EQ(camera_stats.frames_unreadable, 1);
  EXPECT_EQ(seen.log.back(), "stop");
}

TEST(Replay, MissingDirectoryIsAnErrorNamingItUnlessSkipped) {
  const fs::path root = testing::TempDir("replay-missing");
  const fs::path good = WriteScan(root, ScanSpec{});
  ReplayOptions options;
  options.scan_dirs = {root / "nope", good};
  auto replay = Replay::Create(options);
  ASSERT_FALSE(replay.ok());
  EXPECT_NE(replay.error().message.find("nope"), std::string::npos) << replay.error().message;
  options.skip_unloadable_scans = true;
  replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  EXPECT_EQ((*replay)->Stats().scans, 1);
  EXPECT_EQ((*replay)->Stats().scans_skipped, 1);
  ASSERT_FALSE((*replay)->Issues().empty());
  EXPECT_NE((*replay)->Issues().front().find("nope"), std::string::npos);
  ReplayOptions empty;
  EXPECT_FALSE(Replay::Create(empty).ok());
}

TEST(Replay, FaultInjection) {
  const fs::path root = testing::TempDir("replay-faults");
  const fs::path dir = WriteScan(root, ScanSpec{});
  ReplayOptions options;
  options.scan_dirs = {dir};
  options.faults.drop_frames = {1};
  options.faults.wrong_size_frames = {3};
  options.faults.disconnects = {{4, 2}};
  options.faults.position_gaps = {{2, 3}};        // reports 2, 3, 4 vanish
  options.faults.duplicate_timestamps = {7};      // report 7 has report 6's time
  options.faults.out_of_order = {10};             // reports 10 and 11 swapped
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  const auto& recorded = (*replay)->Scans()[0].positions;
  Seen seen;
  RunThreaded(**replay, &seen);
  ASSERT_EQ(seen.frames.size(), 5u);
  EXPECT_EQ(seen.frames[0].frame_id, 0u);
  EXPECT_EQ(seen.frames[1].frame_id, 2u);  // frame 1 dropped: a frame_id gap
  EXPECT_EQ(seen.frames[2].image.cols, 16);
  EXPECT_EQ(seen.frames[2].image.rows, 12);
  EXPECT_EQ(seen.frames[3].image.cols, 32);
  EXPECT_EQ(std::count(seen.log.begin(), seen.log.end(), "error"), 2);
  // The errors come right before frame 4.
  auto it = std::find(seen.log.begin(), seen.log.end(), "error");
  ASSERT_NE(it, seen.log.end());
  EXPECT_EQ(*(it + 2), "frame 4");
  EXPECT_EQ((*replay)->Stats().frames_dropped_by_fault, 1);
  EXPECT_EQ((*replay)->Stats().reports_dropped_by_fault, 3);
  ASSERT_EQ(seen.reports.size(), recorded.size() - 3);
  EXPECT_EQ(seen.reports[1].timestamp_ns, recorded[1].timestamp_ns);
  EXPECT_EQ(seen.reports[2].timestamp_ns, recorded[5].timestamp_ns);
  EXPECT_EQ(seen.reports[4].timestamp_ns, recorded[6].timestamp_ns);  // report 7, duplicated time
  EXPECT_EQ(seen.reports[4].x_mm, recorded[7].x_mm);
  EXPECT_EQ(seen.reports[7].timestamp_ns, recorded[11].timestamp_ns);  // swapped pair
  EXPECT_EQ(seen.reports[8].timestamp_ns, recorded[10].timestamp_ns);
}

TEST(Replay, ClockJumpsAndCanErrorFramesAreInjected) {
  const fs::path root = testing::TempDir("replay-clock");
  ScanSpec spec;
  spec.can_log = true;
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, spec)};
  // Both clocks 5 s later from frame 2's time; the camera's alone 1 s back from frame 4's.
  options.faults.clock_jumps = {{2, 5000, true, true}, {4, -1000, true, false}};
  options.faults.can_errors = {{3, "bus_off", 1}, {3, "controller", 2}, {1000, "restarted", 1}};
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok()) << replay.error().message;
  const Scan& recorded = (*replay)->Scans()[0];
  Seen seen;
  RunThreaded(**replay, &seen);
  ASSERT_EQ(seen.frames.size(), 6u);
  const int64_t jump_ns = recorded.frames[2].timestamp_ns;
  for (size_t k = 0; k < 6; ++k) {
    const int64_t shift = (k >= 2 ? 5000 : 0) * kMs + (k >= 4 ? -1000 : 0) * kMs;
    EXPECT_EQ(seen.frames[k].timestamp_ns, recorded.frames[k].timestamp_ns + shift) << k;
  }
  ASSERT_EQ(seen.reports.size(), recorded.positions.size());
  for (size_t i = 0; i < seen.reports.size(); ++i) {
    const int64_t t = recorded.positions[i].timestamp_ns;
    EXPECT_EQ(seen.reports[i].timestamp_ns, t + (t >= jump_ns ? 5000 * kMs : 0)) << i;
  }
  // The candump lines step with the reports; the error frames come before
  // report 3 (and after the last report, for a number past the scan's).
  std::vector<std::string> errors;
  size_t data_lines = 0;
  for (const auto& line : seen.candump) {
    auto f = ParseCandumpLine(line);
    ASSERT_TRUE(f.ok()) << line;
    if (f->error) {
      errors.push_back(CanErrorClasses(f->id).front());
      continue;
    }
    const int64_t t = recorded.positions[data_lines].timestamp_ns;
    EXPECT_EQ(f->timestamp_ns, t + (t >= jump_ns ? 5000 * kMs : 0)) << line;
    if (errors.size() == 3 && data_lines < 3) ADD_FAILURE() << "error frames before report " << data_lines;
    ++data_lines;
  }
  EXPECT_EQ(errors, (std::vector<std::string>{"bus_off", "controller", "controller"}));
  // ... and each comes decoded, in the same order, with the line's time.
  ASSERT_EQ(seen.can_errors.size(), errors.size());
  for (size_t k = 0; k < errors.size(); ++k) {
    EXPECT_EQ(CanErrorClasses(seen.can_errors[k].classes).front(), errors[k]) << k;
  }
  const CanStats stats = [&] {
    auto positions = (*replay)->Positions();
    return positions->Stats();
  }();
  EXPECT_EQ(stats.errors_by_class.at("bus_off"), 1);
  EXPECT_EQ(stats.errors_by_class.at("controller"), 2);
  EXPECT_EQ(stats.errors_by_class.count("restarted"), 0u);  // report 1000 is in no scan
}

TEST(Replay, PositionsOnlyRetimesOntoTheWallClockAndNeedsNoCamera) {
  const fs::path root = testing::TempDir("replay-positions-only");
  ScanSpec a, b;
  a.can_log = true;
  b.id = "replay-b";
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, a), WriteScan(root, b)};
  options.positions_only = true;
  options.speed = 4;
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok()) << replay.error().message;
  const auto& recorded = (*replay)->Scans()[0].positions;
  auto positions = (*replay)->Positions();
  ASSERT_TRUE(positions->Open().ok());
  std::vector<PositionReport> reports;
  std::vector<int64_t> delivered_wall;  // CLOCK_REALTIME when each report was read
  std::vector<std::string> lines;
  int starts = 0, stops = 0;
  const auto give_up = std::chrono::steady_clock::now() + std::chrono::seconds(20);
  while (!positions->Exhausted() && std::chrono::steady_clock::now() < give_up) {
    pollfd p{positions->Fd(), POLLIN, 0};
    ::poll(&p, 1, 100);
    PositionBatch batch;
    ASSERT_TRUE(positions->Read(&batch).ok());
    const int64_t wall = std::chrono::duration_cast<std::chrono::nanoseconds>(
                             std::chrono::system_clock::now().time_since_epoch()).count();
    for (const auto& r : batch.reports) {
      reports.push_back(r);
      delivered_wall.push_back(wall);
    }
    for (const auto& l : batch.candump_lines) lines.push_back(l);
    for (const auto& c : batch.control) (c.kind == ScanControlEvent::Kind::kStart ? starts : stops)++;
  }
  // Both scans ran to their stop without any camera.
  EXPECT_EQ(starts, 2);
  EXPECT_EQ(stops, 2);
  ASSERT_GT(reports.size(), recorded.size());
  // Each report is stamped on the wall clock, close to when it was read, and
  // the recorded spacing is kept at a quarter.
  for (size_t i = 0; i < reports.size(); ++i) {
    EXPECT_LE(reports[i].timestamp_ns, delivered_wall[i] + 1 * kMs) << i;
    EXPECT_GT(reports[i].timestamp_ns, delivered_wall[i] - 500 * kMs) << i;
  }
  for (size_t i = 1; i < recorded.size(); ++i)
    EXPECT_NEAR(double(reports[i].timestamp_ns - reports[i - 1].timestamp_ns),
                double(recorded[i].timestamp_ns - recorded[i - 1].timestamp_ns) / 4, 1000.0)
        << i;
  // can.log lines move with them.
  ASSERT_EQ(lines.size(), recorded.size());
  auto first = ParseCandumpLine(lines.front());
  ASSERT_TRUE(first.ok());
  EXPECT_EQ(first->timestamp_ns / 1000, reports.front().timestamp_ns / 1000);

  options.speed = 0;
  std::string error;
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("speed > 0"), std::string::npos) << error;
}

TEST(Replay, FaultOptionsAreValidated) {
  ReplayOptions options;
  options.scan_dirs = {"x"};
  std::string error;
  options.faults.disconnects = {{1, 0}};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("grab_errors"), std::string::npos);
  options.faults = {};
  options.faults.duplicate_timestamps = {0};
  EXPECT_FALSE(options.IsValid(&error));
  options.faults = {};
  options.faults.can_errors = {{0, "bus-off", 1}};
  EXPECT_FALSE(options.IsValid(&error));
  EXPECT_NE(error.find("bus-off"), std::string::npos);
  options.faults = {};
  options.faults.clock_jumps = {{0, 0, true, true}};
  EXPECT_FALSE(options.IsValid(&error));
  options.faults = {};
  options.faults.clock_jumps = {{99, 1000, true, true}};
  ASSERT_TRUE(options.IsValid(&error)) << error;
  const fs::path root = testing::TempDir("replay-clock-range");
  options.scan_dirs = {WriteScan(root, ScanSpec{})};
  auto past = Replay::Create(options);
  ASSERT_FALSE(past.ok());
  EXPECT_NE(past.error().message.find("frame 99"), std::string::npos) << past.error().message;
  options.scan_dirs = {"x"};
  options.faults = {};
  options.speed = -1;
  EXPECT_FALSE(options.IsValid(&error));
  options.speed = 2;
  EXPECT_TRUE(options.IsValid(&error)) << error;
}

TEST(Replay, PacedReplayTakesAtLeastTheRecordedTimeOverSpeed) {
  // Only a lower bound: pacing may be slower on a loaded machine, never faster.
  const fs::path root = testing::TempDir("replay-paced");
  ScanSpec spec;  // frames span 20..520 ms, reports to 650 ms
  ReplayOptions options;
  options.scan_dirs = {WriteScan(root, spec)};
  options.speed = 5;  // 650 ms recorded -> at least 130 ms
  auto replay = Replay::Create(options);
  ASSERT_TRUE(replay.ok());
  const auto t0 = std::chrono::steady_clock::now();
  Seen seen;
  RunThreaded(**replay, &seen);
  const double elapsed_ms =
      std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_TRUE(seen.violations.empty());
  EXPECT_EQ(seen.frames.size(), 6u);
  const auto& scan = (*replay)->Scans()[0];
  const double span_ms =
      static_cast<double>(scan.positions.back().timestamp_ns - scan.positions.front().timestamp_ns) / kMs;
  EXPECT_GE(elapsed_ms, span_ms / options.speed * 0.95);
}

}  // namespace
}  // namespace combwatch::drivers
