// The frames' PNG decoder against OpenCV's (libpng) on what the recorder and
// other tools write, and its refusals: whatever it does not decode completely
// it hands back (kUnsupported, kCorrupt) for OpenCV to decode or reject.
#include "core/scan/png_decode.h"

#include <gtest/gtest.h>
#include <libdeflate.h>

#include <fstream>
#include <string>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "tests/tests_common.h"

namespace combwatch {
namespace {

cv::Mat Noise(int w, int h, int type, uint32_t seed) {
  cv::Mat m(h, w, type);
  cv::RNG rng(seed);
  rng.fill(m, cv::RNG::UNIFORM, 0, type == CV_8UC1 ? 256 : 65536);
  // Some smooth structure too, so the encoder's filters have something to do.
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w / 2; ++x) {
      if (type == CV_8UC1) m.at<uint8_t>(y, x) = uint8_t(x * 3 + y);
      else m.at<uint16_t>(y, x) = uint16_t(x * 700 + y * 13);
    }
  return m;
}

std::vector<uint8_t> Encode(const cv::Mat& m, const std::vector<int>& params) {
  std::vector<uint8_t> out;
  EXPECT_TRUE(cv::imencode(".png", m, out, params));
  return out;
}

uint32_t Crc(const uint8_t* p, size_t n) { return libdeflate_crc32(0, p, n); }

void PutBigEndian(uint32_t v, std::vector<uint8_t>* out) {
  for (int s = 24; s >= 0; s -= 8) out->push_back(uint8_t(v >> s));
}

// A chunk with a correct CRC.
std::vector<uint8_t> Chunk(const std::string& type, const std::vector<uint8_t>& data) {
  std::vector<uint8_t> out;
  PutBigEndian(uint32_t(data.size()), &out);
  std::vector<uint8_t> body(type.begin(), type.end());
  body.insert(body.end(), data.begin(), data.end());
  out.insert(out.end(), body.begin(), body.end());
  PutBigEndian(Crc(body.data(), body.size()), &out);
  return out;
}

// The chunks of a PNG: (offset, length, type).
struct ChunkAt {
  size_t at, length;
  std::string type;
};
std::vector<ChunkAt> Chunks(const std::vector<uint8_t>& png) {
  std::vector<ChunkAt> out;
  for (size_t pos = 8; pos + 12 <= png.size();) {
    const size_t length = (size_t(png[pos]) << 24) | (size_t(png[pos + 1]) << 16) | (size_t(png[pos + 2]) << 8) | png[pos + 3];
    out.push_back({pos, length, std::string(png.begin() + long(pos) + 4, png.begin() + long(pos) + 8)});
    pos += length + 12;
  }
  return out;
}

TEST(PngDecode, EqualsOpenCvOnEveryEncoderSetting) {
  for (int type : {CV_8UC1, CV_16UC1})
    for (auto [w, h] : {std::pair{37, 23}, std::pair{1, 1}, std::pair{640, 360}}) {
      const cv::Mat m = Noise(w, h, type, uint32_t(w * h));
      const std::vector<std::vector<int>> settings = {
          {},  // the recorder's: OpenCV's default (level 1, Sub filter, RLE)
          {cv::IMWRITE_PNG_COMPRESSION, 0},
          {cv::IMWRITE_PNG_COMPRESSION, 6},
          {cv::IMWRITE_PNG_COMPRESSION, 9},
          {cv::IMWRITE_PNG_COMPRESSION, 3, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_FILTERED},
          {cv::IMWRITE_PNG_COMPRESSION, 3, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY},
          {cv::IMWRITE_PNG_COMPRESSION, 3, cv::IMWRITE_PNG_STRATEGY, cv::IMWRITE_PNG_STRATEGY_FIXED},
      };
      for (const auto& params : settings) {
        const std::vector<uint8_t> png = Encode(m, params);
        cv::Mat out;
        ASSERT_EQ(DecodeGrayPng(png, &out), PngDecode::kDecoded) << w << "x" << h << " type " << type;
        const cv::Mat ref = cv::imdecode(png, cv::IMREAD_UNCHANGED);
        ASSERT_EQ(out.type(), ref.type());
        ASSERT_EQ(out.size(), ref.size());
        EXPECT_EQ(cv::norm(out, ref, cv::NORM_INF), 0) << w << "x" << h << " type " << type;
      }
    }
}

// Every row filter, 8- and 16-bit, over several IDAT chunks (the committed
// fuzz seeds, written by tests/fuzz/make_seeds.py with each filter in turn).
TEST(PngDecode, EveryFilterAndSplitImageData) {
  for (const char* name : {"filters8.png", "filters16.png"}) {
    const auto path = std::filesystem::path(COMBWATCH_SOURCE_DIR) / "tests/fuzz/corpus/png" / name;
    std::ifstream in(path, std::ios::binary);
    const std::vector<uint8_t> png((std::istreambuf_iterator<char>(in)), {});
    ASSERT_FALSE(png.empty()) << path;
    int idats = 0;
    for (const auto& c : Chunks(png)) idats += c.type == "IDAT";
    EXPECT_GT(idats, 1);
    cv::Mat out;
    ASSERT_EQ(DecodeGrayPng(png, &out), PngDecode::kDecoded) << name;
    const cv::Mat ref = cv::imdecode(png, cv::IMREAD_UNCHANGED);
    ASSERT_FALSE(ref.empty());
    EXPECT_EQ(cv::norm(out, ref, cv::NORM_INF), 0) << name;
  }
}

TEST(PngDecode, DamageIsCorruptNeverAWrongImage) {
  const std::vector<uint8_t> png = Encode(Noise(64, 48, CV_8UC1, 7), {});
  const auto chunks = Chunks(png);
  cv::Mat out;
  // Every truncation.
  for (size_t n = 0; n < png.size(); n += 7)
    EXPECT_EQ(DecodeGrayPng(std::span(png.data(), n), &out), PngDecode::kCorrupt) << "cut at " << n;
  // A flipped bit anywhere in a chunk's type or data breaks its CRC.
  for (const auto& c : chunks)
    for (size_t k = c.at + 4; k < c.at + 8 + c.length; k += 5) {
      std::vector<uint8_t> bad = png;
      bad[k] ^= 0x10;
      EXPECT_NE(DecodeGrayPng(bad, &out), PngDecode::kDecoded) << c.type << " byte " << k;
    }
  // Data that passes the CRC but not the zlib check: a changed byte of the
  // stream with its CRC recomputed.
  for (const auto& c : chunks) {
    if (c.type != "IDAT") continue;
    std::vector<uint8_t> bad = png;
    bad[c.at + 8 + c.length / 2] ^= 0x55;
    const uint32_t crc = Crc(&bad[c.at + 4], c.length + 4);
    for (int s = 0; s < 4; ++s) bad[c.at + 8 + c.length + size_t(s)] = uint8_t(crc >> (24 - 8 * s));
    EXPECT_EQ(DecodeGrayPng(bad, &out), PngDecode::kCorrupt);
  }
}

TEST(PngDecode, WhatItDoesNotCheckCompletelyGoesBack) {
  const std::vector<uint8_t> gray = Encode(Noise(16, 8, CV_8UC1, 3), {});
  cv::Mat out;
  // Colour.
  cv::Mat colour(8, 16, CV_8UC3, cv::Scalar(10, 20, 30));
  EXPECT_EQ(DecodeGrayPng(Encode(colour, {}), &out), PngDecode::kUnsupported);
  // Interlaced: the IHDR's interlace byte set (CRC recomputed).
  std::vector<uint8_t> interlaced = gray;
  interlaced[8 + 8 + 12] = 1;
  const uint32_t crc = Crc(&interlaced[12], 17);
  for (int s = 0; s < 4; ++s) interlaced[8 + 8 + 13 + size_t(s)] = uint8_t(crc >> (24 - 8 * s));
  EXPECT_EQ(DecodeGrayPng(interlaced, &out), PngDecode::kUnsupported);
  // A transparency chunk before the image data.
  const size_t after_ihdr = 8 + 25;
  std::vector<uint8_t> trns(gray.begin(), gray.begin() + long(after_ihdr));
  const std::vector<uint8_t> chunk = Chunk("tRNS", {0, 0});
  trns.insert(trns.end(), chunk.begin(), chunk.end());
  trns.insert(trns.end(), gray.begin() + long(after_ihdr), gray.end());
  EXPECT_EQ(DecodeGrayPng(trns, &out), PngDecode::kUnsupported);
  // An ancillary chunk it does not know is skipped.
  std::vector<uint8_t> text(gray.begin(), gray.begin() + long(after_ihdr));
  const std::vector<uint8_t> t = Chunk("tEXt", {'k', 0, 'v'});
  text.insert(text.end(), t.begin(), t.end());
  text.insert(text.end(), gray.begin() + long(after_ihdr), gray.end());
  ASSERT_EQ(DecodeGrayPng(text, &out), PngDecode::kDecoded);
  EXPECT_EQ(cv::norm(out, cv::imdecode(gray, cv::IMREAD_UNCHANGED), cv::NORM_INF), 0);
  // Not a PNG at all.
  EXPECT_EQ(DecodeGrayPng(std::vector<uint8_t>(100, 0), &out), PngDecode::kCorrupt);
}

// A header that claims more pixels than its image data can hold is corrupt,
// and is refused before anything the size of the claim is allocated: deflate
// inflates at most 1032:1. Without the check this test allocates the 562 GB
// its header claims (std::bad_alloc).
TEST(PngDecode, AHeaderBeyondItsDataIsCorrupt) {
  const std::vector<uint8_t> small = Encode(Noise(16, 8, CV_8UC1, 5), {});
  std::vector<uint8_t> huge(small.begin(), small.begin() + 8);
  std::vector<uint8_t> ihdr;
  PutBigEndian(1u << 19, &ihdr);  // 2^19 x 2^20 8-bit pixels: 562 GB filtered
  PutBigEndian(1u << 20, &ihdr);
  for (uint8_t b : {8, 0, 0, 0, 0}) ihdr.push_back(b);
  const auto header = Chunk("IHDR", ihdr);
  huge.insert(huge.end(), header.begin(), header.end());
  for (const auto& c : Chunks(small))
    if (c.type != "IHDR") huge.insert(huge.end(), small.begin() + long(c.at), small.begin() + long(c.at + c.length + 12));
  cv::Mat out;
  EXPECT_EQ(DecodeGrayPng(huge, &out), PngDecode::kCorrupt);
  // The most compressible real image (all zeros, level 9: over 300:1) still decodes.
  const cv::Mat zeros(2000, 3000, CV_8UC1, cv::Scalar(0));
  const std::vector<uint8_t> packed = Encode(zeros, {cv::IMWRITE_PNG_COMPRESSION, 9});
  EXPECT_GT(zeros.total() / packed.size(), 300u);
  ASSERT_EQ(DecodeGrayPng(packed, &out), PngDecode::kDecoded);
  EXPECT_EQ(cv::countNonZero(out), 0);
  EXPECT_EQ(out.size(), zeros.size());
}

}  // namespace
}  // namespace combwatch
