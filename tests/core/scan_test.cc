#include "core/scan/scan.h"

#include <sys/resource.h>

#include <gtest/gtest.h>

#include <array>
#include <csignal>
#include <cstdint>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "core/scan/can.h"
#include "core/scan/scan_internal.h"
#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

constexpr int kWidth = 8;
constexpr int kHeight = 6;

void WriteFile(const fs::path& path, const std::string& bytes) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  out << bytes;
  ASSERT_TRUE(out.good()) << path;
}

std::string ReadFile(const fs::path& path) {
  std::ifstream in(path, std::ios::binary);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

std::string MetaJson(const std::string& extra = "", const std::string& size = "[8, 6]",
                     const std::string& format = "combwatch-scan/1") {
  return "{\"format\": \"" + format +
         "\", \"scan_id\": \"t-1\", \"robot\": \"r1\", \"side\": \"B\", \"pixel_size_um\": 40.0, "
         "\"image_size\": " + size + extra + "}";
}

cv::Mat TestImage(int seed, int type = CV_8UC1) {
  cv::Mat m(kHeight, kWidth, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, type == CV_16UC1 ? 65535 : 255);
  return m;
}

// A valid hand-written scan: frames 0..3 at 1000, 2000, 3000, 4000 ns and
// positions spanning [0, 100000] ns.
fs::path MakeBaseScan(const std::string& name) {
  const fs::path dir = testing::TempDir(name);
  WriteFile(dir / "scan.json", MetaJson());
  fs::create_directories(dir / "frames");
  std::string csv = "index,timestamp_ns,file\n";
  for (int k = 0; k < 4; ++k) {
    const std::string file = "frame_00000" + std::to_string(k) + ".png";
    EXPECT_TRUE(cv::imwrite((dir / "frames" / file).string(), TestImage(k)));
    csv += std::to_string(k) + "," + std::to_string(1000 * (k + 1)) + "," + file + "\n";
  }
  WriteFile(dir / "frames.csv", csv);
  WriteFile(dir / "positions.csv", "timestamp_ns,x_mm,y_mm\n0,0,0\n100000,100,50\n");
  return dir;
}

Scan MustLoad(const fs::path& dir) {
  auto r = LoadScan(dir);
  EXPECT_TRUE(r.ok()) << (r.ok() ? "" : r.error().message);
  return r.ok() ? std::move(*r) : Scan{};
}

std::string AllIssues(const Scan& scan) {
  std::string s;
  for (const auto& i : scan.issues) s += i.ToString() + "\n";
  return s;
}

bool HasIssue(const Scan& scan, const std::string& file, int line, const std::string& contains = "") {
  for (const auto& i : scan.issues)
    if (i.file == file && i.line == line && i.message.find(contains) != std::string::npos) return true;
  return false;
}

int CountIssues(const Scan& scan, const std::string& file) {
  int n = 0;
  for (const auto& i : scan.issues) n += i.file == file;
  return n;
}

std::vector<int> Indices(const Scan& scan) {
  std::vector<int> out;
  for (const auto& f : scan.frames) out.push_back(f.index);
  return out;
}

bool SameImage(const cv::Mat& a, const cv::Mat& b) {
  return a.type() == b.type() && a.size() == b.size() && cv::countNonZero(a != b) == 0;
}

// ---------------------------------------------------------------------------
// Hand-crafted image headers

uint32_t Crc32(const uint8_t* p, size_t n) {
  uint32_t c = 0xFFFFFFFFu;
  for (size_t i = 0; i < n; ++i) {
    c ^= p[i];
    for (int k = 0; k < 8; ++k) c = (c >> 1) ^ (0xEDB88320u & (0u - (c & 1u)));
  }
  return c ^ 0xFFFFFFFFu;
}

void PutBe32(std::string* s, uint32_t v) {
  for (int k = 3; k >= 0; --k) s->push_back(static_cast<char>((v >> (8 * k)) & 0xFF));
}

void PutChunk(std::string* png, const std::string& type, const std::string& data) {
  PutBe32(png, static_cast<uint32_t>(data.size()));
  const std::string body = type + data;
  *png += body;
  PutBe32(png, Crc32(reinterpret_cast<const uint8_t*>(body.data()), body.size()));
}

// A PNG that is only a signature, an IHDR and an IEND: no pixel data.
std::string PngHeaderOnly(uint32_t width, uint32_t height, int bit_depth = 8, int colour_type = 0) {
  std::string png = "\x89PNG\r\n\x1a\n";
  std::string ihdr;
  PutBe32(&ihdr, width);
  PutBe32(&ihdr, height);
  ihdr += static_cast<char>(bit_depth);
  ihdr += static_cast<char>(colour_type);
  ihdr += std::string(3, '\0');  // compression, filter, interlace
  PutChunk(&png, "IHDR", ihdr);
  PutChunk(&png, "IEND", "");
  return png;
}

// A big-endian TIFF whose first IFD has width, height, bits and samples.
std::string TiffHeaderOnly(uint32_t width, uint32_t height, uint16_t bits, uint16_t samples) {
  std::string t = "MM";
  t += '\0';
  t += '\x2a';
  PutBe32(&t, 8);
  auto put16 = [&](uint16_t v) {
    t.push_back(static_cast<char>(v >> 8));
    t.push_back(static_cast<char>(v & 0xFF));
  };
  put16(4);
  auto entry_long = [&](uint16_t tag, uint32_t v) {
    put16(tag);
    put16(4);  // LONG
    PutBe32(&t, 1);
    PutBe32(&t, v);
  };
  auto entry_short = [&](uint16_t tag, uint16_t v) {
    put16(tag);
    put16(3);  // SHORT
    PutBe32(&t, 1);
    put16(v);
    put16(0);
  };
  entry_long(256, width);
  entry_long(257, height);
  entry_short(258, bits);
  entry_short(277, samples);
  PutBe32(&t, 0);  // no next IFD
  return t;
}

// ---------------------------------------------------------------------------
// Writer -> reader round trips

ScanMeta TestMeta() {
  return ScanMeta{.scan_id = "hive0-A-20240815T100000Z",
                  .robot = "aroba-1",
                  .side = "A",
                  .pixel_size_um = 40.0,
                  .width = kWidth,
                  .height = kHeight,
                  .mm_to_px = {25.0, 0.0, 0.0, -25.0}};  // y flipped
}

void RoundTrip(int type) {
  const fs::path root = testing::TempDir(type == CV_8UC1 ? "ScanRoundTrip8" : "ScanRoundTrip16");
  const fs::path partial = root / "scan.partial";
  auto writer = ScanWriter::Create(partial, TestMeta());
  ASSERT_TRUE(writer.ok()) << writer.error().message;

  const int64_t t0 = 1723716000000000000LL;
  std::vector<cv::Mat> images, heatmaps;
  std::vector<Affine2> truth;
  for (int k = 0; k < 3; ++k) {
    images.push_back(TestImage(10 + k, type));
    heatmaps.push_back(TestImage(20 + k, CV_8UC1));
    truth.push_back({1.0 + 1e-4 * k, 1.0 / 3.0, 123.456789012 * k, -1e-17, 0.9999, 1.0 / 7.0});
  }
  // Positions cover the frames; written interleaved, as the recorder does.
  ASSERT_TRUE(writer->AddPosition({t0, 0.0, 0.0}).ok());
  for (int k = 0; k < 3; ++k) {
    const Status s = writer->AddFrame(k, t0 + 250000000LL * k + 125000000LL, images[k], heatmaps[k]);
    ASSERT_TRUE(s.ok()) << s.error().message;
    ASSERT_TRUE(writer->AddPosition({t0 + 250000000LL * (k + 1), 10.0 * (k + 1), -1.234567 * (k + 1)}).ok());
  }
  ASSERT_TRUE(writer->WriteTruth(truth).ok());
  EXPECT_EQ(writer->dir(), partial);
  auto final_dir = writer->Finish();
  ASSERT_TRUE(final_dir.ok()) << final_dir.error().message;
  EXPECT_EQ(*final_dir, root / "scan");
  EXPECT_EQ(writer->dir(), root / "scan");
  EXPECT_FALSE(fs::exists(partial));
  EXPECT_FALSE(writer->AddPosition({t0 + 10000000000LL, 0, 0}).ok());  // finished

  EXPECT_NE(ReadFile(*final_dir / "scan.json").find("\"format\": \"combwatch-scan/1\""), std::string::npos);
  EXPECT_EQ(ReadFile(*final_dir / "frames.csv").substr(0, 24), "index,timestamp_ns,file\n");

  const Scan scan = MustLoad(*final_dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_EQ(scan.meta.scan_id, "hive0-A-20240815T100000Z");
  EXPECT_EQ(scan.meta.robot, "aroba-1");
  EXPECT_EQ(scan.meta.side, "A");
  EXPECT_EQ(scan.meta.pixel_size_um, 40.0);
  EXPECT_EQ(scan.meta.width, kWidth);
  EXPECT_EQ(scan.meta.height, kHeight);
  EXPECT_EQ(scan.meta.mm_to_px, (std::array<double, 4>{25.0, 0.0, 0.0, -25.0}));
  ASSERT_EQ(scan.frames.size(), 3u);
  ASSERT_EQ(scan.positions.size(), 4u);
  EXPECT_EQ(scan.positions[3].timestamp_ns, t0 + 750000000LL);
  EXPECT_NEAR(scan.positions[3].y_mm, -1.234567 * 3, 1e-6);
  EXPECT_TRUE(scan.has_heatmaps);
  ASSERT_TRUE(scan.has_truth);
  ASSERT_EQ(scan.truth.size(), 3u);
  for (int k = 0; k < 3; ++k) {
    EXPECT_EQ(scan.frames[k].index, k);
    EXPECT_EQ(scan.frames[k].timestamp_ns, t0 + 250000000LL * k + 125000000LL);
    EXPECT_EQ(scan.frames[k].file, "frame_00000" + std::to_string(k) + ".png");
    // Half-way between two position rows.
    ASSERT_TRUE(scan.frame_position_mm[k]);
    EXPECT_NEAR((*scan.frame_position_mm[k])[0], 10.0 * k + 5.0, 1e-9);
    EXPECT_NEAR((*scan.frame_position_mm[k])[1], -1.234567 * (k + 0.5), 1e-6);
    const auto px = scan.OdometryPx(k);
    ASSERT_TRUE(px);
    EXPECT_NEAR((*px)[0], 25.0 * (10.0 * k + 5.0), 1e-6);
    EXPECT_NEAR((*px)[1], -25.0 * -1.234567 * (k + 0.5), 1e-4);
    // The linear part round-trips exactly, the translation to 1e-9 px.
    EXPECT_EQ(scan.truth[k].a, truth[k].a);
    EXPECT_EQ(scan.truth[k].b, truth[k].b);
    EXPECT_EQ(scan.truth[k].c, truth[k].c);
    EXPECT_EQ(scan.truth[k].d, truth[k].d);
    EXPECT_NEAR(scan.truth[k].tx, truth[k].tx, 1e-9);
    EXPECT_NEAR(scan.truth[k].ty, truth[k].ty, 1e-9);

    auto image = LoadFrameImage(scan, k);
    ASSERT_TRUE(image.ok()) << image.error().message;
    EXPECT_EQ(image->type(), type);
    EXPECT_TRUE(SameImage(*image, images[k]));
    auto heat = LoadHeatmap(scan, k);
    ASSERT_TRUE(heat.ok()) << heat.error().message;
    EXPECT_TRUE(SameImage(*heat, heatmaps[k]));
  }
  EXPECT_FALSE(LoadFrameImage(scan, 3).ok());  // out of range
}

TEST(ScanRoundTrip, EightBit) { RoundTrip(CV_8UC1); }
TEST(ScanRoundTrip, SixteenBit) { RoundTrip(CV_16UC1); }

TEST(ScanRoundTrip, SixteenBitKeepsValuesAbove255) {
  const fs::path dir = testing::TempDir("ScanRoundTrip16Values") / "s";
  auto writer = ScanWriter::Create(dir, TestMeta());
  ASSERT_TRUE(writer.ok()) << writer.error().message;
  cv::Mat image(kHeight, kWidth, CV_16UC1, cv::Scalar(60000));
  image.at<uint16_t>(1, 2) = 1;
  image.at<uint16_t>(5, 7) = 4096;
  ASSERT_TRUE(writer->AddFrame(0, 10, image).ok());
  ASSERT_TRUE(writer->AddPosition({0, 0, 0}).ok());
  ASSERT_TRUE(writer->AddPosition({20, 1, 1}).ok());
  auto final_dir = writer->Finish();
  ASSERT_TRUE(final_dir.ok());
  EXPECT_EQ(*final_dir, dir);  // no ".partial": not renamed
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_FALSE(scan.has_heatmaps);
  EXPECT_FALSE(scan.has_truth);
  auto loaded = LoadFrameImage(scan, 0);
  ASSERT_TRUE(loaded.ok()) << loaded.error().message;
  EXPECT_EQ(loaded->at<uint16_t>(0, 0), 60000);
  EXPECT_EQ(loaded->at<uint16_t>(1, 2), 1);
  EXPECT_EQ(loaded->at<uint16_t>(5, 7), 4096);
  EXPECT_FALSE(LoadHeatmap(scan, 0).ok());  // no heatmaps/
}

TEST(ScanWriter, PartialRenameRefusesExistingTarget) {
  const fs::path root = testing::TempDir("ScanWriterPartial");
  fs::create_directories(root / "taken");
  EXPECT_FALSE(ScanWriter::Create(root / "taken.partial", TestMeta()).ok());

  auto writer = ScanWriter::Create(root / "late.partial", TestMeta());
  ASSERT_TRUE(writer.ok()) << writer.error().message;
  ASSERT_TRUE(writer->AddFrame(0, 5, TestImage(1)).ok());
  fs::create_directories(root / "late");  // appears while recording
  auto finished = writer->Finish();
  ASSERT_FALSE(finished.ok());
  EXPECT_NE(finished.error().message.find("already exists"), std::string::npos) << finished.error().message;
  EXPECT_TRUE(fs::exists(root / "late.partial" / "frames" / "frame_000000.png"));
  EXPECT_TRUE(fs::is_empty(root / "late"));
}

// A disk that refuses an append half-way (here RLIMIT_FSIZE, which cuts the
// write at the limit and then fails with EFBIG, as a full disk cuts it with
// ENOSPC) must not leave a partial row behind, neither now nor when the file
// is closed later.
TEST(ScanWriter, ARefusedAppendLeavesNoPartialRow) {
  const fs::path root = testing::TempDir("ScanWriterRefusedAppend");
  auto writer = ScanWriter::Create(root / "s.partial", TestMeta());
  ASSERT_TRUE(writer.ok()) << writer.error().message;
  const int64_t t0 = 1723716000000000000LL;
  ASSERT_TRUE(writer->AddPosition({t0, 0.0, 0.0}).ok());
  ASSERT_TRUE(writer->AddFrame(0, t0 + 5, TestImage(1)).ok());
  ASSERT_TRUE(writer->AddPosition({t0 + 10, 1.5, 0.0}).ok());
  const fs::path positions = root / "s.partial" / "positions.csv";
  const uintmax_t good_size = fs::file_size(positions);

  rlimit saved{};
  ASSERT_EQ(::getrlimit(RLIMIT_FSIZE, &saved), 0);
  auto* const old_handler = std::signal(SIGXFSZ, SIG_IGN);
  rlimit tight = saved;
  tight.rlim_cur = good_size + 7;  // room for 7 bytes of the next row
  ASSERT_EQ(::setrlimit(RLIMIT_FSIZE, &tight), 0);
  const Status refused = writer->AddPosition({t0 + 20, 3.0, 0.0});
  ::setrlimit(RLIMIT_FSIZE, &saved);
  std::signal(SIGXFSZ, old_handler);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("(EFBIG)"), std::string::npos) << refused.error().message;
  EXPECT_EQ(fs::file_size(positions), good_size);

  // The disk takes writes again: the scan goes on and closes without a defect.
  ASSERT_TRUE(writer->AddPosition({t0 + 30, 4.5, 0.0}).ok());
  auto done = writer->Finish();
  ASSERT_TRUE(done.ok()) << done.error().message;
  auto scan = LoadScan(*done);
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  for (const auto& issue : scan->issues) ADD_FAILURE() << issue.ToString();
  ASSERT_EQ(scan->positions.size(), 3u);
  EXPECT_EQ(scan->positions.back().timestamp_ns, t0 + 30);
  EXPECT_EQ(scan->frames.size(), 1u);
}

TEST(ScanWriter, RejectsInputTheReaderWouldReject) {
  const fs::path root = testing::TempDir("ScanWriterRejects");
  ScanMeta bad = TestMeta();
  bad.pixel_size_um = 0;
  EXPECT_FALSE(ScanWriter::Create(root / "a", bad).ok());
  fs::create_directories(root / "full");
  WriteFile(root / "full" / "x", "x");
  EXPECT_FALSE(ScanWriter::Create(root / "full", TestMeta()).ok());

  auto writer = ScanWriter::Create(root / "b", TestMeta());
  ASSERT_TRUE(writer.ok()) << writer.error().message;
  EXPECT_FALSE(writer->AddFrame(0, 10, cv::Mat(kHeight, kWidth, CV_32FC1, cv::Scalar(0))).ok());
  EXPECT_FALSE(writer->AddFrame(0, 10, cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(0))).ok());
  EXPECT_FALSE(writer->AddFrame(0, 10, cv::Mat(kHeight + 1, kWidth, CV_8UC1, cv::Scalar(0))).ok());
  EXPECT_FALSE(writer->AddFrame(0, 10, TestImage(0), cv::Mat(kHeight, kWidth, CV_16UC1, cv::Scalar(0))).ok());
  EXPECT_FALSE(writer->AddFrame(-1, 10, TestImage(0)).ok());
  ASSERT_TRUE(writer->AddFrame(0, 10, TestImage(0)).ok());
  EXPECT_FALSE(writer->AddFrame(0, 20, TestImage(0)).ok());  // duplicate index
  EXPECT_FALSE(writer->AddFrame(1, 10, TestImage(0)).ok());  // same timestamp
  ASSERT_TRUE(writer->AddPosition({5, 0, 0}).ok());
  EXPECT_FALSE(writer->AddPosition({5, 1, 1}).ok());
  EXPECT_FALSE(writer->AddPosition({6, std::nan(""), 1}).ok());
  EXPECT_FALSE(writer->AddCanLogLine("(1.0) can0 123#00\n(2.0) can0 123#00").ok());
  EXPECT_FALSE(writer->WriteTruth({Affine2{1, 0, std::nan(""), 0, 1, 0}}).ok());
  ASSERT_TRUE(writer->Finish().ok());
  EXPECT_FALSE(writer->Finish().ok());
  // Rejected frames left nothing behind.
  EXPECT_EQ(ReadFile(root / "b" / "frames.csv"), "index,timestamp_ns,file\n0,10,frame_000000.png\n");
}

TEST(ScanWriter, CanLogOnlyScanIsReadFromCanLog) {
  const fs::path root = testing::TempDir("ScanWriterCanLog");
  auto writer = ScanWriter::Create(root / "s.partial", TestMeta());
  ASSERT_TRUE(writer.ok());
  const int64_t t0 = 1723716000000000000LL;
  for (int k = 0; k < 3; ++k) {
    CanFrame f;
    f.timestamp_ns = t0 + 1000000000LL * k;
    f.id = 0x310;
    f.len = 8;
    const int32_t x_um = -1000 * k, y_um = 500 * k;
    for (int b = 0; b < 4; ++b) {
      f.data[b] = static_cast<uint8_t>(static_cast<uint32_t>(x_um) >> (8 * b));
      f.data[4 + b] = static_cast<uint8_t>(static_cast<uint32_t>(y_um) >> (8 * b));
    }
    ASSERT_TRUE(writer->AddCanLogLine(FormatCandumpLine(f)).ok());
  }
  ASSERT_TRUE(writer->AddFrame(0, t0 + 1500000000LL, TestImage(0)).ok());
  auto dir = writer->Finish();
  ASSERT_TRUE(dir.ok()) << dir.error().message;
  EXPECT_FALSE(fs::exists(*dir / "positions.csv"));
  const Scan scan = MustLoad(*dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_EQ(scan.can.frames, 3);
  EXPECT_EQ(scan.can.position_reports, 3);
  ASSERT_EQ(scan.positions.size(), 3u);
  ASSERT_EQ(scan.frame_position_mm.size(), 1u);
  ASSERT_TRUE(scan.frame_position_mm[0]);
  EXPECT_NEAR((*scan.frame_position_mm[0])[0], -1.5, 1e-12);
  EXPECT_NEAR((*scan.frame_position_mm[0])[1], 0.75, 1e-12);
}

// ---------------------------------------------------------------------------
// scan.json and the fatal errors

TEST(ScanMetaLoad, BaseScanLoadsCleanlyWithDefaultOdometry) {
  const fs::path dir = MakeBaseScan("ScanMetaBase");
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_EQ(Indices(scan), (std::vector<int>{0, 1, 2, 3}));
  EXPECT_EQ(scan.meta.side, "B");
  EXPECT_EQ(scan.meta.mm_to_px, (std::array<double, 4>{25.0, 0.0, 0.0, 25.0}));  // 1000 / 40

  WriteFile(dir / "scan.json", "{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"robot\": \"r\", "
                               "\"side\": \"A\", \"pixel_size_um\": 20, \"image_size\": [8, 6], "
                               "\"future_key\": {\"ignored\": true}}");
  EXPECT_EQ(MustLoad(dir).meta.mm_to_px, (std::array<double, 4>{50.0, 0.0, 0.0, 50.0}));
}

TEST(ScanMetaLoad, ExplicitMmToPxWithFlippedAxis) {
  const fs::path dir = MakeBaseScan("ScanMetaMmToPx");
  WriteFile(dir / "scan.json", MetaJson(", \"odometry\": {\"mm_to_px\": [[-25.0, 0.5], [0.0, 25.0]]}"));
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.frames.size(), 4u);
  EXPECT_EQ(scan.meta.mm_to_px, (std::array<double, 4>{-25.0, 0.5, 0.0, 25.0}));
  // frame 1 at t=2000: position (2, 1) mm.
  const auto px = scan.OdometryPx(1);
  ASSERT_TRUE(px);
  EXPECT_NEAR((*px)[0], -25.0 * 2 + 0.5 * 1, 1e-9);
  EXPECT_NEAR((*px)[1], 25.0, 1e-9);
  EXPECT_FALSE(scan.OdometryPx(99));
}

TEST(ScanMetaLoad, InvalidScanJsonIsAnError) {
  const fs::path dir = MakeBaseScan("ScanMetaInvalid");
  struct Case {
    std::string json;
    std::string mentions;
  };
  const std::vector<Case> cases = {
      {MetaJson("", "[8, 6]", "combwatch-scan/2"), "combwatch-scan/2"},
      {"{\"scan_id\": \"t\"}", "format"},
      {"{\"format\": \"combwatch-scan/1\", \"robot\": \"r\", \"side\": \"A\", \"pixel_size_um\": 40, "
       "\"image_size\": [8, 6]}",
       "scan_id"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": 5, \"robot\": \"r\", \"side\": \"A\", "
       "\"pixel_size_um\": 40, \"image_size\": [8, 6]}",
       "scan_id"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"side\": \"A\", \"pixel_size_um\": 40, "
       "\"image_size\": [8, 6]}",
       "robot"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"robot\": \"r\", \"pixel_size_um\": 40, "
       "\"image_size\": [8, 6]}",
       "side"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"robot\": \"r\", \"side\": \"A\", "
       "\"pixel_size_um\": 0, \"image_size\": [8, 6]}",
       "pixel_size_um"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"robot\": \"r\", \"side\": \"A\", "
       "\"pixel_size_um\": -40, \"image_size\": [8, 6]}",
       "pixel_size_um"},
      {"{\"format\": \"combwatch-scan/1\", \"scan_id\": \"t\", \"robot\": \"r\", \"side\": \"A\", "
       "\"image_size\": [8, 6]}",
       "pixel_size_um"},
      {MetaJson("", "[0, 6]"), "image_size"},
      {MetaJson("", "[8, -6]"), "image_size"},
      {MetaJson("", "[8, 6, 1]"), "image_size"},
      {MetaJson("", "[8.5, 6]"), "image_size"},
      {MetaJson("", "\"8x6\""), "image_size"},
      {MetaJson(", \"odometry\": {\"mm_to_px\": [[25, 0], [0]]}"), "mm_to_px"},
      {MetaJson(", \"odometry\": {\"mm_to_px\": [[25, 0], [0, \"x\"]]}"), "mm_to_px"},
      {MetaJson(", \"odometry\": 3"), "odometry"},
      {"{\"format\": \"combwatch-scan/1\", ", "JSON"},
      {"[1, 2]", "object"},
  };
  for (const auto& c : cases) {
    WriteFile(dir / "scan.json", c.json);
    auto r = LoadScan(dir);
    ASSERT_FALSE(r.ok()) << c.json;
    EXPECT_NE(r.error().message.find("scan.json"), std::string::npos) << r.error().message;
    EXPECT_NE(r.error().message.find(c.mentions), std::string::npos) << r.error().message;
  }
  fs::remove(dir / "scan.json");
  EXPECT_FALSE(LoadScan(dir).ok());
}

TEST(ScanMetaLoad, MissingFramesCsvIsAnError) {
  const fs::path dir = MakeBaseScan("ScanMetaNoFramesCsv");
  fs::remove(dir / "frames.csv");
  auto r = LoadScan(dir);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("frames.csv"), std::string::npos) << r.error().message;
  fs::create_directories(dir / "frames.csv");  // a directory is no better
  EXPECT_FALSE(LoadScan(dir).ok());
}

// ---------------------------------------------------------------------------
// frames.csv

TEST(ScanFramesCsv, MalformedRowsBecomeIssuesAndTheRestLoads) {
  const fs::path dir = MakeBaseScan("ScanFramesMalformed");
  WriteFile(dir / "frames.csv",
            "index,timestamp_ns,file\n"           // 1
            "0,1000,frame_000000.png\n"           // 2 ok
            "1,2000\n"                            // 3 column count
            "x,3000,frame_000001.png\n"           // 4 non-numeric index
            "1,abc,frame_000001.png\n"            // 5 non-numeric timestamp
            "1,2000,frame_000001.png\n"           // 6 ok
            "1,2500,frame_000001.png\n"           // 7 duplicate index
            "2,1500,frame_000002.png\n"           // 8 timestamp not increasing
            "3,4000,../../etc/passwd\n"           // 9 leaves frames/
            "4,5000,/etc/passwd\n"                // 10 absolute
            "5,6000,missing.png\n"                // 11 missing file
            "6,7000,frame_000003.png,extra\n"     // 12 column count
            "7,8000,frame_000003.png\n"           // 13 ok
            "-1,9000,frame_000002.png\n"          // 14 negative index
            "8,9000,frame_000002.png\n");         // 15 ok
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(Indices(scan), (std::vector<int>{0, 1, 7, 8}));
  EXPECT_EQ(scan.frames[2].file, "frame_000003.png");
  ASSERT_EQ(scan.frame_position_mm.size(), 4u);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 3, "3 columns")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 4, "index")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 5, "timestamp")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 7, "duplicate index")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 8, "not increasing")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 9, "\"..\" is not allowed")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 10, "absolute")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 11, "does not exist")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 12, "3 columns")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 14, "index")) << AllIssues(scan);
  EXPECT_EQ(CountIssues(scan, "frames.csv"), 10) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 10u) << AllIssues(scan);
}

TEST(ScanFramesCsv, SymlinkOutOfFramesIsRejected) {
  const fs::path dir = MakeBaseScan("ScanFramesSymlink");
  fs::create_symlink("../scan.json", dir / "frames" / "escape.png");
  fs::create_directory_symlink(dir.parent_path(), dir / "frames" / "up");
  fs::create_symlink("frame_000000.png", dir / "frames" / "alias.png");  // stays inside: fine
  WriteFile(dir / "frames.csv",
            "index,timestamp_ns,file\n"
            "0,1000,escape.png\n"
            "1,2000,up/x.png\n"
            "2,3000,alias.png\n"
            "3,4000,./frame_000003.png\n"
            "4,5000,.\n");
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(Indices(scan), (std::vector<int>{2, 3}));
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 2, "outside")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 3, "outside")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 6, "outside")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 3u) << AllIssues(scan);
  // LoadFrameImage checks again, for a Scan changed after loading.
  Scan changed = scan;
  changed.frames[0].file = "../scan.json";
  EXPECT_FALSE(LoadFrameImage(changed, 0).ok());
  changed.frames[0].file = "escape.png";
  auto r = LoadFrameImage(changed, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("outside"), std::string::npos) << r.error().message;
  EXPECT_TRUE(LoadFrameImage(scan, 0).ok());
}

TEST(ScanFramesCsv, ToleratesCrLfAndATrailingEmptyLine) {
  const fs::path dir = MakeBaseScan("ScanFramesCrLf");
  WriteFile(dir / "frames.csv",
            "index,timestamp_ns,file\r\n0,1000,frame_000000.png\r\n1,2000,frame_000001.png\r\n\r\n");
  WriteFile(dir / "positions.csv", "timestamp_ns,x_mm,y_mm\r\n0,0,0\r\n100000,100,50\r\n\n");
  Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  ASSERT_EQ(Indices(scan), (std::vector<int>{0, 1}));
  EXPECT_EQ(scan.frames[1].file, "frame_000001.png");
  EXPECT_EQ(scan.positions.size(), 2u);

  // An empty line in the middle is an issue; no final newline is fine.
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,1000,frame_000000.png\n\n1,2000,frame_000001.png");
  scan = MustLoad(dir);
  EXPECT_EQ(Indices(scan), (std::vector<int>{0, 1}));
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 3, "empty line")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 1u) << AllIssues(scan);
}

TEST(ScanFramesCsv, WrongHeaderIgnoresTheFile) {
  const fs::path dir = MakeBaseScan("ScanFramesHeader");
  WriteFile(dir / "frames.csv", "index,timestamp,file\n0,1000,frame_000000.png\n");
  Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.frames.empty());
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 1, "header")) << AllIssues(scan);
  WriteFile(dir / "frames.csv", "");
  scan = MustLoad(dir);
  EXPECT_TRUE(scan.frames.empty());
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 1, "header")) << AllIssues(scan);
}

TEST(ScanFramesCsv, OverlongLineIsRejectedAndMissingFramesDirReportedOnce) {
  const fs::path dir = MakeBaseScan("ScanFramesLong");
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,1000," + std::string(5000, 'a') +
                                    ".png\n1,2000,frame_000001.png\n");
  Scan scan = MustLoad(dir);
  EXPECT_EQ(Indices(scan), (std::vector<int>{1}));
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 2, "longer than 4096")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 1u) << AllIssues(scan);

  fs::remove_all(dir / "frames");
  scan = MustLoad(dir);
  EXPECT_TRUE(scan.frames.empty());
  EXPECT_TRUE(HasIssue(scan, "frames", 0, "missing")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 2u) << AllIssues(scan);  // plus the long line
}

TEST(ScanFramesCsv, IssuesPerFileAreCapped) {
  const fs::path dir = MakeBaseScan("ScanFramesCap");
  std::string csv = "index,timestamp_ns,file\n";
  for (int i = 0; i < 1000; ++i) csv += "bad\n";
  WriteFile(dir / "frames.csv", csv);
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.issues.size(), 201u);
  EXPECT_NE(scan.issues.back().message.find("800 more"), std::string::npos) << scan.issues.back().message;
}

// ---------------------------------------------------------------------------
// positions.csv and interpolation

TEST(ScanPositionsCsv, MalformedRowsBecomeIssues) {
  const fs::path dir = MakeBaseScan("ScanPositionsMalformed");
  WriteFile(dir / "positions.csv",
            "timestamp_ns,x_mm,y_mm\n"  // 1
            "0,0,0\n"                   // 2 ok
            "10,1,2,3\n"                // 3 columns
            "20,abc,0\n"                // 4 non-numeric
            "20,nan,0\n"                // 5 not finite
            "20,2,4\n"                  // 6 ok
            "20,3,6\n"                  // 7 equal timestamp
            "15,3,6\n"                  // 8 decreasing
            "1.5e3,3,6\n"               // 9 timestamp not an integer
            "40000,6,12\n");            // 10 ok
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.positions.size(), 3u);
  EXPECT_EQ(scan.positions[1].timestamp_ns, 20);
  EXPECT_EQ(scan.positions[1].x_mm, 2.0);
  EXPECT_EQ(scan.positions[2].y_mm, 12.0);
  for (int line : {3, 4, 5, 7, 8, 9}) EXPECT_TRUE(HasIssue(scan, "positions.csv", line)) << line << "\n" << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "positions.csv", 7, "not increasing"));
  EXPECT_EQ(CountIssues(scan, "positions.csv"), 6) << AllIssues(scan);
  EXPECT_EQ(CountIssues(scan, "frames.csv"), 0) << AllIssues(scan);
}

// Bounded input (docs/security.md, "Input bounds"): the samples kept from
// positions.csv or can.log are capped; the first one beyond is reported and
// the rest left out, the kept prefix still positions frames.
TEST(ScanPositionsCsv, SampleCountIsBounded) {
  const fs::path dir = MakeBaseScan("positions_bounded");
  WriteFile(dir / "positions.csv", "timestamp_ns,x_mm,y_mm\n0,0,0\n2500,25,0\n5000,50,0\n7500,75,0\n");
  scan_detail::ScanReadBounds bounds;
  bounds.max_position_samples = 2;
  auto r = scan_detail::LoadScanBounded(dir, bounds);
  ASSERT_TRUE(r.ok()) << r.error().message;
  ASSERT_EQ(r->positions.size(), 2u);
  EXPECT_EQ(r->positions.back().timestamp_ns, 2500);
  EXPECT_TRUE(HasIssue(*r, "positions.csv", 4, "more than 2 position samples")) << AllIssues(*r);
  EXPECT_EQ(CountIssues(*r, "positions.csv"), 1) << AllIssues(*r);
  ASSERT_TRUE(r->frame_position_mm[1].has_value());  // 2000 ns lies inside [0, 2500]
  EXPECT_DOUBLE_EQ((*r->frame_position_mm[1])[0], 20.0);
  EXPECT_FALSE(r->frame_position_mm[2].has_value());  // 3000 ns: beyond the kept span
}

TEST(ScanCanLog, SampleCountIsBounded) {
  const fs::path dir = MakeBaseScan("can_log_bounded");
  fs::remove(dir / "positions.csv");
  std::string log;
  for (int k = 0; k < 4; ++k) {
    CanFrame frame;
    frame.timestamp_ns = 2000 * k;
    frame.id = 0x310;
    frame.len = 8;
    frame.data[0] = static_cast<uint8_t>(k);
    log += FormatCandumpLine(frame) + "\n";
  }
  WriteFile(dir / "can.log", log);
  scan_detail::ScanReadBounds bounds;
  bounds.max_position_samples = 3;
  auto r = scan_detail::LoadScanBounded(dir, bounds);
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->positions.size(), 3u);
  EXPECT_EQ(r->can.position_reports, 4);  // every report was read and decoded
  EXPECT_TRUE(HasIssue(*r, "can.log", 4, "more than 3 position samples")) << AllIssues(*r);
}

TEST(ScanPositionsCsv, WrongHeaderLeavesFramesUnpositioned) {
  const fs::path dir = MakeBaseScan("ScanPositionsHeader");
  WriteFile(dir / "positions.csv", "timestamp_ns,x,y\n0,0,0\n100000,1,1\n");
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.positions.empty());
  EXPECT_TRUE(HasIssue(scan, "positions.csv", 1, "header")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "positions.csv", 0, "no valid position")) << AllIssues(scan);
  ASSERT_EQ(scan.frame_position_mm.size(), 4u);
  for (const auto& p : scan.frame_position_mm) EXPECT_FALSE(p);
}

TEST(ScanInterpolation, LinearInsideTheSpanNothingOutside) {
  const fs::path dir = MakeBaseScan("ScanInterpolation");
  WriteFile(dir / "positions.csv", "timestamp_ns,x_mm,y_mm\n1000,0,0\n2000,10,-20\n4000,10,20\n");
  std::string csv = "index,timestamp_ns,file\n";
  const int64_t times[] = {999, 1000, 1250, 2000, 3000, 4000, 4001};
  for (int k = 0; k < 7; ++k) csv += std::to_string(k) + "," + std::to_string(times[k]) + ",frame_000000.png\n";
  WriteFile(dir / "frames.csv", csv);
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.frames.size(), 7u);
  ASSERT_EQ(scan.frame_position_mm.size(), 7u);
  const auto& p = scan.frame_position_mm;
  EXPECT_FALSE(p[0]);
  ASSERT_TRUE(p[1] && p[2] && p[3] && p[4] && p[5]);
  EXPECT_EQ(*p[1], (std::array<double, 2>{0, 0}));       // exactly the first sample
  EXPECT_DOUBLE_EQ((*p[2])[0], 2.5);
  EXPECT_DOUBLE_EQ((*p[2])[1], -5.0);
  EXPECT_EQ(*p[3], (std::array<double, 2>{10, -20}));    // exactly a middle sample
  EXPECT_DOUBLE_EQ((*p[4])[0], 10.0);
  EXPECT_DOUBLE_EQ((*p[4])[1], 0.0);
  EXPECT_EQ(*p[5], (std::array<double, 2>{10, 20}));     // exactly the last sample
  EXPECT_FALSE(p[6]);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 2, "outside the position time span")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 8, "outside the position time span")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 2u) << AllIssues(scan);
  const auto px = scan.OdometryPx(2);
  ASSERT_TRUE(px);
  EXPECT_DOUBLE_EQ((*px)[0], 62.5);
  EXPECT_DOUBLE_EQ((*px)[1], -125.0);
  EXPECT_FALSE(scan.OdometryPx(0));
}

TEST(ScanInterpolation, ExtremeTimestampsDoNotOverflow) {
  const fs::path dir = MakeBaseScan("ScanInterpolationExtreme");
  WriteFile(dir / "positions.csv", "timestamp_ns,x_mm,y_mm\n-9000000000000000000,0,0\n9000000000000000000,18,0\n");
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,0,frame_000000.png\n");
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.frame_position_mm.size(), 1u);
  ASSERT_TRUE(scan.frame_position_mm[0]);
  EXPECT_NEAR((*scan.frame_position_mm[0])[0], 9.0, 1e-9);
}

TEST(ScanPositions, NeitherPositionsCsvNorCanLog) {
  const fs::path dir = MakeBaseScan("ScanPositionsNone");
  fs::remove(dir / "positions.csv");
  const Scan scan = MustLoad(dir);
  EXPECT_EQ(scan.frames.size(), 4u);
  ASSERT_EQ(scan.frame_position_mm.size(), 4u);
  for (const auto& p : scan.frame_position_mm) EXPECT_FALSE(p);
  ASSERT_EQ(scan.issues.size(), 1u) << AllIssues(scan);
  EXPECT_NE(scan.issues[0].message.find("can.log"), std::string::npos);
}

// ---------------------------------------------------------------------------
// can.log

TEST(ScanCanLog, DefaultLayoutStatsAndIssues) {
  const fs::path dir = MakeBaseScan("ScanCanLogDefault");
  fs::remove(dir / "positions.csv");
  WriteFile(dir / "can.log",
            "(1000.000000) can0 310#18FCFFFF30F8FFFF\n"        // 1 (-1, -2) mm
            "(1000.100000) can0 123#DEADBEEF\n"                // 2 other id
            "(1000.200000) can0 20000004#0004000000000000\n"   // 3 error frame
            "this is garbage\n"                                // 4 bad line
            "(1000.500000) can0 310#E8030000D0070000\n"        // 5 (1, 2) mm
            "(1000.600000) can0 310#E803\n"                    // 6 too short
            "(1000.400000) can0 310#E8030000D0070000\n"        // 7 time goes back
            "(1001.000000) can0 310#D0070000A00F0000\r\n"      // 8 (2, 4) mm
            "\n");
  WriteFile(dir / "frames.csv",
            "index,timestamp_ns,file\n"
            "0,1000250000000,frame_000000.png\n"
            "1,1000750000000,frame_000001.png\n"
            "2,1002000000000,frame_000002.png\n");
  const Scan scan = MustLoad(dir);
  EXPECT_EQ(scan.can.frames, 7);
  EXPECT_EQ(scan.can.error_frames, 1);
  EXPECT_EQ(scan.can.bad_lines, 1);
  EXPECT_EQ(scan.can.position_reports, 4);
  ASSERT_EQ(scan.positions.size(), 3u);
  ASSERT_EQ(scan.frame_position_mm.size(), 3u);
  EXPECT_EQ(scan.positions[0].timestamp_ns, 1000000000000LL);
  EXPECT_DOUBLE_EQ(scan.positions[0].x_mm, -1.0);
  EXPECT_DOUBLE_EQ(scan.positions[0].y_mm, -2.0);
  EXPECT_DOUBLE_EQ(scan.positions[2].x_mm, 2.0);
  EXPECT_DOUBLE_EQ(scan.positions[2].y_mm, 4.0);
  ASSERT_TRUE(scan.frame_position_mm[0] && scan.frame_position_mm[1]);
  EXPECT_NEAR((*scan.frame_position_mm[0])[0], 0.0, 1e-12);
  EXPECT_NEAR((*scan.frame_position_mm[0])[1], 0.0, 1e-12);
  EXPECT_NEAR((*scan.frame_position_mm[1])[0], 1.5, 1e-12);
  EXPECT_NEAR((*scan.frame_position_mm[1])[1], 3.0, 1e-12);
  EXPECT_FALSE(scan.frame_position_mm[2]);
  EXPECT_TRUE(HasIssue(scan, "can.log", 4)) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "can.log", 6, "too short")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "can.log", 7, "not increasing")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "frames.csv", 4, "outside")) << AllIssues(scan);
  EXPECT_EQ(scan.issues.size(), 4u) << AllIssues(scan);
}

TEST(ScanCanLog, PositionsCsvWinsOverCanLog) {
  const fs::path dir = MakeBaseScan("ScanCanLogPrecedence");
  WriteFile(dir / "can.log", "garbage\n");
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_EQ(scan.can.frames, 0);
  EXPECT_EQ(scan.positions.size(), 2u);
}

TEST(ScanCanLog, GantryDbcIsUsed) {
  const fs::path dir = MakeBaseScan("ScanCanLogDbc");
  fs::remove(dir / "positions.csv");
  WriteFile(dir / "gantry.dbc",
            "VERSION \"\"\n"
            "BU_: Gantry\n"
            "BO_ 2147485201 GantryPosition: 6 Gantry\n"  // extended 0x611
            " SG_ X : 7|24@0- (0.01,-100) [0|0] \"mm\" Vector__XXX\n"
            " SG_ Y : 31|16@0+ (0.1,0) [0|0] \"mm\" Vector__XXX\n");
  WriteFile(dir / "can.log",
            "(0.000000) can0 00000611#FFFF9C012C00\n"   // (-101, 30)
            "(0.000000500) can0 310#E8030000D0070000\n" // default layout id: ignored now
            "(0.000010) can0 00000611#000064000000\n");  // X = 100 -> -99, Y = 0
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,5000,frame_000000.png\n");
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.issues.empty()) << AllIssues(scan);
  EXPECT_EQ(scan.can.frames, 3);
  EXPECT_EQ(scan.can.position_reports, 2);
  ASSERT_EQ(scan.positions.size(), 2u);
  ASSERT_EQ(scan.frame_position_mm.size(), 1u);
  EXPECT_DOUBLE_EQ(scan.positions[0].x_mm, -101.0);
  EXPECT_DOUBLE_EQ(scan.positions[0].y_mm, 30.0);
  ASSERT_TRUE(scan.frame_position_mm[0]);
  EXPECT_NEAR((*scan.frame_position_mm[0])[0], -100.0, 1e-9);
  EXPECT_NEAR((*scan.frame_position_mm[0])[1], 15.0, 1e-9);
}

TEST(ScanCanLog, BrokenDbcIsAnIssueAndNothingIsGuessed) {
  const fs::path dir = MakeBaseScan("ScanCanLogBadDbc");
  fs::remove(dir / "positions.csv");
  WriteFile(dir / "gantry.dbc", "VERSION \"\"\n\nBO_ 784 GantryPosition: 8 Gantry\n SG_ X : 0|32@3- (1,0) [0|0] \"mm\" N\n");
  WriteFile(dir / "can.log", "(0.000000) can0 310#E8030000D0070000\n(0.000010) can0 310#E8030000D0070000\n");
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(HasIssue(scan, "gantry.dbc", 4)) << AllIssues(scan);
  EXPECT_EQ(scan.can.frames, 2);
  EXPECT_TRUE(scan.positions.empty());
  for (const auto& p : scan.frame_position_mm) EXPECT_FALSE(p);

  WriteFile(dir / "gantry.dbc", "BO_ 784 Other: 8 Gantry\n");
  const Scan other = MustLoad(dir);
  EXPECT_TRUE(HasIssue(other, "gantry.dbc", 0, "GantryPosition")) << AllIssues(other);
  EXPECT_TRUE(other.positions.empty());
}

// ---------------------------------------------------------------------------
// truth.csv

TEST(ScanTruth, MissingAndBadRowsAreReported) {
  const fs::path dir = MakeBaseScan("ScanTruth");
  WriteFile(dir / "truth.csv",
            "index,a,b,tx,c,d,ty\n"      // 1
            "0,1,0,10.5,0,1,-3\n"        // 2
            "2,1,0,x,0,1,0\n"            // 3 non-numeric
            "3,1,0,1,0,1\n"              // 4 columns
            "3,0.5,0.25,7,-0.25,0.5,8\n" // 5
            "3,1,0,0,0,1,0\n");          // 6 duplicate
  const Scan scan = MustLoad(dir);
  ASSERT_TRUE(scan.has_truth);
  ASSERT_EQ(scan.truth.size(), 4u);
  EXPECT_EQ(scan.truth[0].tx, 10.5);
  EXPECT_EQ(scan.truth[0].ty, -3.0);
  EXPECT_EQ(scan.truth[3].ToArray(), (std::array<double, 6>{0.5, 0.25, 7, -0.25, 0.5, 8}));
  EXPECT_EQ(scan.truth[1].ToArray(), Affine2::Identity().ToArray());
  for (int line : {3, 4, 6}) EXPECT_TRUE(HasIssue(scan, "truth.csv", line)) << line << "\n" << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "truth.csv", 0, "frame 1")) << AllIssues(scan);
  EXPECT_TRUE(HasIssue(scan, "truth.csv", 0, "frame 2")) << AllIssues(scan);
  EXPECT_EQ(CountIssues(scan, "truth.csv"), 5) << AllIssues(scan);
}

// ---------------------------------------------------------------------------
// Images

TEST(ScanImage, HugePngHeaderIsRejectedBeforeDecoding) {
  const fs::path dir = MakeBaseScan("ScanImageHugePng");
  WriteFile(dir / "frames" / "frame_000000.png", PngHeaderOnly(100000, 100000));
  Scan scan = MustLoad(dir);
  auto r = LoadFrameImage(scan, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("100000x100000"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("limit"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("frame_000000.png"), std::string::npos) << r.error().message;

  // Even when scan.json agrees with the header, the limit holds.
  WriteFile(dir / "scan.json", MetaJson("", "[100000, 100000]"));
  scan = MustLoad(dir);
  r = LoadFrameImage(scan, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("limit"), std::string::npos) << r.error().message;
  EXPECT_EQ(r.error().message.find("decode"), std::string::npos) << r.error().message;
  // Tighter limits are honoured too.
  WriteFile(dir / "scan.json", MetaJson());
  scan = MustLoad(dir);
  EXPECT_TRUE(LoadFrameImage(scan, 1).ok());
  EXPECT_FALSE(LoadFrameImage(scan, 1, ImageLimits{4, 4}).ok());
}

TEST(ScanImage, HugeTiffHeaderIsRejectedBeforeDecoding) {
  const fs::path dir = MakeBaseScan("ScanImageHugeTiff");
  WriteFile(dir / "frames" / "big.tif", TiffHeaderOnly(100000, 100000, 8, 1));
  WriteFile(dir / "frames" / "rgb.tif", TiffHeaderOnly(kWidth, kHeight, 8, 3));
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,1000,big.tif\n1,2000,rgb.tif\n");
  const Scan scan = MustLoad(dir);
  auto r = LoadFrameImage(scan, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("100000x100000"), std::string::npos) << r.error().message;
  r = LoadFrameImage(scan, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("samples per pixel"), std::string::npos) << r.error().message;
}

TEST(ScanImage, TruncatedOrGarbageFilesAreErrors) {
  const fs::path dir = MakeBaseScan("ScanImageTruncated");
  std::vector<uchar> png;
  cv::Mat noise(60, 80, CV_8UC1);
  cv::randu(noise, 0, 255);
  ASSERT_TRUE(cv::imencode(".png", noise, png));
  WriteFile(dir / "scan.json", MetaJson("", "[80, 60]"));
  const std::string full(png.begin(), png.end());
  WriteFile(dir / "frames" / "frame_000000.png", full.substr(0, full.size() / 2));
  WriteFile(dir / "frames" / "frame_000001.png", full.substr(0, 20));
  WriteFile(dir / "frames" / "frame_000002.png", "GIF89a not an image we read");
  WriteFile(dir / "frames" / "frame_000003.png", "");
  const Scan scan = MustLoad(dir);
  ASSERT_EQ(scan.frames.size(), 4u);
  for (size_t k = 0; k < 4; ++k) {
    auto r = LoadFrameImage(scan, k);
    EXPECT_FALSE(r.ok()) << k;
    if (!r.ok()) {
      EXPECT_NE(r.error().message.find("frames/frame_00000"), std::string::npos) << r.error().message;
    }
  }
  EXPECT_NE(LoadFrameImage(scan, 0).error().message.find("decode"), std::string::npos);
  EXPECT_NE(LoadFrameImage(scan, 1).error().message.find("truncated"), std::string::npos);
  WriteFile(dir / "frames" / "frame_000000.png", full);
  EXPECT_TRUE(LoadFrameImage(scan, 0).ok());
}

TEST(ScanImage, WrongSizeColourOrDepthIsAnError) {
  const fs::path dir = MakeBaseScan("ScanImageWrong");
  ASSERT_TRUE(cv::imwrite((dir / "frames" / "frame_000000.png").string(), cv::Mat(kHeight, kWidth + 1, CV_8UC1, cv::Scalar(1))));
  ASSERT_TRUE(cv::imwrite((dir / "frames" / "frame_000001.png").string(), cv::Mat(kHeight, kWidth, CV_8UC3, cv::Scalar(1, 2, 3))));
  WriteFile(dir / "frames" / "frame_000002.png", PngHeaderOnly(kWidth, kHeight, 4, 0));
  const Scan scan = MustLoad(dir);
  auto r = LoadFrameImage(scan, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("9x6"), std::string::npos) << r.error().message;
  r = LoadFrameImage(scan, 1);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("colour type 2"), std::string::npos) << r.error().message;
  r = LoadFrameImage(scan, 2);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("4 bits"), std::string::npos) << r.error().message;
}

TEST(ScanImage, TiffFramesOfBothDepths) {
  const fs::path dir = MakeBaseScan("ScanImageTiff");
  const cv::Mat eight = TestImage(5), sixteen = TestImage(6, CV_16UC1);
  ASSERT_TRUE(cv::imwrite((dir / "frames" / "a.tif").string(), eight));
  ASSERT_TRUE(cv::imwrite((dir / "frames" / "b.tiff").string(), sixteen));
  WriteFile(dir / "frames.csv", "index,timestamp_ns,file\n0,1000,a.tif\n1,2000,b.tiff\n");
  const Scan scan = MustLoad(dir);
  auto a = LoadFrameImage(scan, 0);
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_TRUE(SameImage(*a, eight));
  auto b = LoadFrameImage(scan, 1);
  ASSERT_TRUE(b.ok()) << b.error().message;
  EXPECT_TRUE(SameImage(*b, sixteen));
}

TEST(ScanImage, HeatmapMustBeEightBitAndPresent) {
  const fs::path dir = MakeBaseScan("ScanImageHeatmap");
  fs::create_directories(dir / "heatmaps");
  ASSERT_TRUE(cv::imwrite((dir / "heatmaps" / "frame_000000.png").string(), TestImage(3, CV_16UC1)));
  ASSERT_TRUE(cv::imwrite((dir / "heatmaps" / "frame_000001.png").string(), TestImage(4)));
  const Scan scan = MustLoad(dir);
  EXPECT_TRUE(scan.has_heatmaps);
  auto r = LoadHeatmap(scan, 0);
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find("heatmaps/frame_000000.png"), std::string::npos) << r.error().message;
  EXPECT_NE(r.error().message.find("16 bits"), std::string::npos) << r.error().message;
  auto ok = LoadHeatmap(scan, 1);
  ASSERT_TRUE(ok.ok()) << ok.error().message;
  EXPECT_TRUE(SameImage(*ok, TestImage(4)));
  EXPECT_FALSE(LoadHeatmap(scan, 2).ok());  // absent
}

TEST(ScanIssueText, ToString) {
  EXPECT_EQ((ScanIssue{"frames.csv", 12, "timestamp not increasing"}).ToString(),
            "frames.csv:12: timestamp not increasing");
  EXPECT_EQ((ScanIssue{"positions.csv", 0, "missing"}).ToString(), "positions.csv: missing");
}

}  // namespace
}  // namespace combwatch
