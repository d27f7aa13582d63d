// PLY/PCD readers and writers: round trips in every format, the real PCL
// files, and rejection of malformed headers, counts and bodies.
#include "core/pointcloud/pointcloud.h"

#include <fstream>
#include <random>

#include <gtest/gtest.h>

#include "tests/tests_common.h"

namespace combwatch::pointcloud {
namespace {

PointCloud RandomCloud(size_t n, uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<float> d(0, 3);
  PointCloud c;
  for (size_t i = 0; i < n; ++i) c.points.emplace_back(d(rng), d(rng), d(rng));
  // repeated values, so the LZF coder finds back references
  for (size_t i = 0; i < n / 2; ++i) c.points.push_back(c.points[i % 7]);
  return c;
}

void ExpectSame(const PointCloud& a, const PointCloud& b) {
  ASSERT_EQ(a.size(), b.size());
  for (size_t i = 0; i < a.size(); ++i) ASSERT_EQ(a.points[i], b.points[i]) << "point " << i;
}

TEST(PointCloud, PlyRoundTripsInEveryFormat) {
  const auto dir = testing::TempDir("ply_round_trip");
  const PointCloud c = RandomCloud(500, 1);
  for (auto f : {PlyFormat::kAscii, PlyFormat::kBinaryLittleEndian, PlyFormat::kBinaryBigEndian}) {
    const auto path = dir / ("c" + std::to_string(int(f)) + ".ply");
    ASSERT_TRUE(WritePly(path, c, f).ok());
    auto back = ReadPointCloud(path);
    ASSERT_TRUE(back.ok()) << back.error().message;
    ExpectSame(c, *back);
  }
}

TEST(PointCloud, PcdRoundTripsInEveryFormat) {
  const auto dir = testing::TempDir("pcd_round_trip");
  const PointCloud c = RandomCloud(500, 2);
  for (auto f : {PcdFormat::kAscii, PcdFormat::kBinary, PcdFormat::kBinaryCompressed}) {
    const auto path = dir / ("c" + std::to_string(int(f)) + ".pcd");
    ASSERT_TRUE(WritePcd(path, c, f).ok());
    auto back = ReadPointCloud(path);
    ASSERT_TRUE(back.ok()) << back.error().message;
    ExpectSame(c, *back);
  }
}

TEST(PointCloud, LzfCompressesRepeatsAndRoundTrips) {
  std::vector<uint8_t> data(10000);
  for (size_t i = 0; i < data.size(); ++i) data[i] = static_cast<uint8_t>((i % 97) ^ (i / 1000));
  auto packed = LzfCompress(data.data(), data.size());
  EXPECT_LT(packed.size(), data.size() / 4);
  auto back = LzfDecompress(packed.data(), packed.size(), data.size());
  ASSERT_TRUE(back.ok()) << back.error().message;
  EXPECT_EQ(*back, data);
  EXPECT_FALSE(LzfDecompress(packed.data(), packed.size(), data.size() + 1).ok());
  EXPECT_FALSE(LzfDecompress(packed.data(), packed.size() - 1, data.size()).ok());
}

TEST(PointCloud, PlyWithFacesAndExtraPropertiesKeepsVertices) {
  const std::string ascii =
      "ply\nformat ascii 1.0\ncomment x\nelement vertex 3\nproperty double x\nproperty uchar red\nproperty float y\n"
      "property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
      "1 255 2 3\n4 0 5 6\n7 1 8 9\n3 0 1 2\n";
  auto c = ParsePly(ascii, "a.ply");
  ASSERT_TRUE(c.ok()) << c.error().message;
  ASSERT_EQ(c->size(), 3u);
  EXPECT_EQ(c->points[2], Eigen::Vector3f(7, 8, 9));
}

void ExpectError(const Result<PointCloud>& r, const std::string& needle) {
  ASSERT_FALSE(r.ok());
  EXPECT_NE(r.error().message.find(needle), std::string::npos) << r.error().message;
}

TEST(PointCloud, PlyRejectsMalformedInput) {
  const std::string head = "ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\n";
  ExpectError(ParsePly("plx\n", "a.ply"), "a.ply:1: not a PLY file");
  ExpectError(ParsePly("ply\nformat ascii 2.0\n", "a.ply"), "a.ply:2: bad format line");
  ExpectError(ParsePly("ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\n", "a.ply"), "no end_header");
  ExpectError(ParsePly("ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nend_header\n1 2\n", "a.ply"),
              "lacks x, y or z");
  ExpectError(ParsePly("ply\nformat ascii 1.0\nelement vertex 1\nproperty flaot x\nend_header\n", "a.ply"), "a.ply:4: unknown property type");
  ExpectError(ParsePly(head + "1 2 3\n", "a.ply"), "file ends after 1 of 2 vertex rows");
  ExpectError(ParsePly(head + "1 2 3\n4 5\n", "a.ply"), "a.ply:9: vertex row has too few or bad values");
  ExpectError(ParsePly(head + "1 2 3\n4 5 6 7\n", "a.ply"), "a.ply:9: vertex row has 4 values");
  ExpectError(ParsePly(head + "1 2 3\n4 5 6\n7 8 9\n", "a.ply"), "a.ply:10: data after the last declared element");
  ExpectError(ParsePly(head + "1 2 3\n4 x 6\n", "a.ply"), "a.ply:9");
  // binary: cut short and too long
  const auto dir = testing::TempDir("ply_bad");
  PointCloud c = RandomCloud(10, 3);
  ASSERT_TRUE(WritePly(dir / "b.ply", c, PlyFormat::kBinaryLittleEndian).ok());
  std::ifstream in(dir / "b.ply", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ExpectError(ParsePly(bytes.substr(0, bytes.size() - 5), "b.ply"), "binary body cut short in vertex 14 of 15");
  ExpectError(ParsePly(bytes + "xx", "b.ply"), "2 bytes after the last declared element");
  std::string huge = bytes;
  huge.replace(huge.find("vertex 15"), 9, "vertex 999999999");
  ExpectError(ParsePly(huge, "b.ply"), "exceeds what the file can hold");
}

TEST(PointCloud, PcdRejectsMalformedInput) {
  const std::string head = "VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\nWIDTH 2\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 2\n";
  EXPECT_TRUE(ParsePcd(head + "DATA ascii\n1 2 3\n4 5 6\n", "a.pcd").ok());
  ExpectError(ParsePcd("VERSION 0.7\nFIELDS x y z\nSIZE 4 4\nTYPE F F F\nWIDTH 1\nDATA ascii\n1 2 3\n", "a.pcd"),
              "a.pcd:2: 3 FIELDS but 2 SIZE");
  ExpectError(ParsePcd("VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F Q\nWIDTH 1\nDATA ascii\n1 2 3\n", "a.pcd"), "bad TYPE 'Q'");
  ExpectError(ParsePcd("FIELDS x y\nSIZE 4 4\nTYPE F F\nWIDTH 1\nDATA ascii\n1 2\n", "a.pcd"), "FIELDS lacks x, y or z");
  ExpectError(ParsePcd("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 2\nHEIGHT 2\nPOINTS 3\nDATA ascii\n", "a.pcd"),
              "WIDTH*HEIGHT = 4 but POINTS = 3");
  ExpectError(ParsePcd("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\nBOGUS 1\nDATA ascii\n", "a.pcd"), "a.pcd:5: unknown header keyword");
  ExpectError(ParsePcd("FIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nWIDTH 1\n", "a.pcd"), "no DATA line");
  ExpectError(ParsePcd(head + "DATA ascii\n1 2 3\n", "a.pcd"), "file ends after 1 of 2 points");
  ExpectError(ParsePcd(head + "DATA ascii\n1 2 3\n4 5\n", "a.pcd"), "a.pcd:12: point has 2 values");
  ExpectError(ParsePcd(head + "DATA ascii\n1 2 3\n4 5 6\n7 8 9\n", "a.pcd"), "a.pcd:13: more points than POINTS declares");
  ExpectError(ParsePcd(head + "DATA ascii\n1 2 3\n4 y 6\n", "a.pcd"), "a.pcd:12: bad y value");
  ExpectError(ParsePcd(head + "DATA binary\n" + std::string(20, '\0'), "a.pcd"), "binary body cut short: 20 bytes");
  ExpectError(ParsePcd(head + "DATA binary\n" + std::string(25, '\0'), "a.pcd"), "1 bytes after the declared 2 points");
  ExpectError(ParsePcd(head + "DATA weird\n", "a.pcd"), "unknown DATA kind");
  // binary_compressed: cut short, wrong declared size, corrupt stream
  const auto dir = testing::TempDir("pcd_bad");
  ASSERT_TRUE(WritePcd(dir / "c.pcd", RandomCloud(100, 4), PcdFormat::kBinaryCompressed).ok());
  std::ifstream in(dir / "c.pcd", std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  ExpectError(ParsePcd(bytes.substr(0, bytes.size() - 10), "c.pcd"), "binary_compressed body cut short");
  const size_t body = bytes.find("DATA binary_compressed\n") + 23;
  std::string wrong = bytes;
  wrong[body + 4] ^= 0x10;  // uncompressed size
  ExpectError(ParsePcd(wrong, "c.pcd"), "binary_compressed declares");
  std::string corrupt = bytes;
  corrupt[body + 8] = static_cast<char>(0xff);  // first control byte: a back reference before the start
  ExpectError(ParsePcd(corrupt, "c.pcd"), "c.pcd: binary_compressed: LZF");
}

TEST(PointCloud, ReadsTheRealPclScans) {
  const std::filesystem::path dir = COMBWATCH_BINARY_DIR "/testdata/pcl";
  const auto bunny = dir / "bun0.pcd", table = dir / "table_scene_mug_stereo_textured.pcd";
  if (!std::filesystem::exists(bunny) || !std::filesystem::exists(table))
    GTEST_SKIP() << "python3-pcl's example scans not fetched into " << dir << " (apt-get download failed at configure time)";
  auto b = ReadPcd(bunny);
  ASSERT_TRUE(b.ok()) << b.error().message;
  EXPECT_EQ(b->size(), 112586u);
  EXPECT_EQ(RemoveNonFinite(*b).size(), b->size());
  auto t = ReadPcd(table);
  ASSERT_TRUE(t.ok()) << t.error().message;
  EXPECT_EQ(t->size(), 640u * 480u);  // organised: NaN holes kept
  const size_t finite = RemoveNonFinite(*t).size();
  EXPECT_GT(finite, 100000u);
  EXPECT_LT(finite, t->size());
  // written back compressed and read again: the same finite points
  const auto out = testing::TempDir("pcl_real") / "t.pcd";
  ASSERT_TRUE(WritePcd(out, RemoveNonFinite(*t), PcdFormat::kBinaryCompressed).ok());
  auto again = ReadPcd(out);
  ASSERT_TRUE(again.ok()) << again.error().message;
  ExpectSame(RemoveNonFinite(*t), *again);
}

}  // namespace
}  // namespace combwatch::pointcloud
