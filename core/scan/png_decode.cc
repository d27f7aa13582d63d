#include "core/scan/png_decode.h"

#include <libdeflate.h>

#include <cstdlib>
#include <cstring>
#include <memory>
#include <vector>

namespace combwatch {

namespace {

uint32_t BigEndian32(const uint8_t* p) {
  return (uint32_t(p[0]) << 24) | (uint32_t(p[1]) << 16) | (uint32_t(p[2]) << 8) | uint32_t(p[3]);
}

struct DecompressorDeleter {
  void operator()(libdeflate_decompressor* d) const { libdeflate_free_decompressor(d); }
};

// One per thread: allocating it costs more than inflating a small frame.
libdeflate_decompressor* ThreadDecompressor() {
  thread_local std::unique_ptr<libdeflate_decompressor, DecompressorDeleter> d(libdeflate_alloc_decompressor());
  return d.get();
}

// Reverses the filter of one row of `n` bytes in place; `prior` is the
// unfiltered row above (zeros for the first), `Bpp` the bytes per pixel. The
// left neighbour is carried in a register: through memory, every byte would
// wait for the store of the one before (3 ms for a 1920x1080 frame).
template <size_t Bpp>
bool Unfilter(int type, uint8_t* row, const uint8_t* prior, size_t n) {
  uint8_t left[Bpp] = {};
  uint8_t up_left[Bpp] = {};
  switch (type) {
    case 0:
      return true;
    case 1:
      for (size_t x = 0; x < n; x += Bpp)
        for (size_t b = 0; b < Bpp; ++b) row[x + b] = left[b] = uint8_t(row[x + b] + left[b]);
      return true;
    case 2:
      for (size_t x = 0; x < n; ++x) row[x] = uint8_t(row[x] + prior[x]);
      return true;
    case 3:
      for (size_t x = 0; x < n; x += Bpp)
        for (size_t b = 0; b < Bpp; ++b)
          row[x + b] = left[b] = uint8_t(row[x + b] + ((unsigned(left[b]) + unsigned(prior[x + b])) >> 1));
      return true;
    case 4:
      for (size_t x = 0; x < n; x += Bpp)
        for (size_t b = 0; b < Bpp; ++b) {
          const int a = left[b], up = prior[x + b], c = up_left[b];
          const int p = a + up - c;
          const int pa = std::abs(p - a), pb = std::abs(p - up), pc = std::abs(p - c);
          const int predicted = (pa <= pb && pa <= pc) ? a : (pb <= pc ? up : c);
          row[x + b] = left[b] = uint8_t(row[x + b] + predicted);
          up_left[b] = uint8_t(up);
        }
      return true;
    default:
      return false;
  }
}

}  // namespace

PngDecode DecodeGrayPng(std::span<const uint8_t> file, cv::Mat* out) {
  static constexpr uint8_t kSignature[8] = {0x89, 'P', 'N', 'G', '\r', '\n', 0x1a, '\n'};
  if (file.size() < 8 || std::memcmp(file.data(), kSignature, 8) != 0) return PngDecode::kCorrupt;
  size_t pos = 8;
  uint32_t width = 0, height = 0;
  int depth = 0;
  bool header = false, ended = false, in_idat = false, idat_done = false;
  std::vector<uint8_t> idat;
  size_t idat_bytes = 0;
  // First pass: chunk structure and CRCs; the image data's size.
  std::vector<std::pair<size_t, size_t>> idat_ranges;
  while (!ended) {
    if (file.size() - pos < 12) return PngDecode::kCorrupt;
    const uint32_t length = BigEndian32(&file[pos]);
    if (length > 0x7fffffffu || file.size() - pos - 12 < length) return PngDecode::kCorrupt;
    const uint8_t* type = &file[pos + 4];
    const uint8_t* data = &file[pos + 8];
    const uint32_t crc = BigEndian32(data + length);
    if (libdeflate_crc32(0, type, size_t(length) + 4) != crc) return PngDecode::kCorrupt;
    const bool is_idat = std::memcmp(type, "IDAT", 4) == 0;
    if (!header) {
      if (std::memcmp(type, "IHDR", 4) != 0 || length != 13) return PngDecode::kCorrupt;
      width = BigEndian32(data);
      height = BigEndian32(data + 4);
      depth = data[8];
      const int colour = data[9], compression = data[10], filter = data[11], interlace = data[12];
      if (width == 0 || height == 0 || width > 0x7fffffffu || height > 0x7fffffffu || compression != 0 ||
          filter != 0 || interlace > 1)
        return PngDecode::kCorrupt;
      if (colour != 0 || (depth != 8 && depth != 16) || interlace != 0) return PngDecode::kUnsupported;
      header = true;
    } else if (is_idat) {
      if (idat_done) return PngDecode::kCorrupt;  // IDAT chunks must be consecutive
      in_idat = true;
      idat_ranges.emplace_back(pos + 8, length);
      idat_bytes += length;
    } else {
      if (in_idat) idat_done = true;
      if (std::memcmp(type, "IEND", 4) == 0) ended = true;
      else if (std::memcmp(type, "tRNS", 4) == 0) return PngDecode::kUnsupported;
      else if (std::memcmp(type, "IHDR", 4) == 0) return PngDecode::kCorrupt;
      else if (!(type[0] & 0x20)) return PngDecode::kUnsupported;  // an unknown critical chunk (PLTE on gray...)
    }
    pos += size_t(length) + 12;
  }
  if (idat_ranges.empty()) return PngDecode::kCorrupt;
  const size_t bpp = size_t(depth / 8);
  const size_t row_bytes = size_t(width) * bpp;
  if (row_bytes + 1 > (size_t(1) << 40) / height) return PngDecode::kUnsupported;
  const size_t filtered_bytes = (row_bytes + 1) * height;
  // Deflate inflates at most 1032:1 (a 258-byte match in two bits), so image
  // data shorter than a 1032nd of what the header promises is truncated: say
  // so before allocating what the header claims (a 170-byte file claiming 8 x
  // 100663296 16-bit pixels asked for 1.6 GB).
  if (filtered_bytes / 1032 > idat_bytes) return PngDecode::kCorrupt;

  const uint8_t* stream = nullptr;
  if (idat_ranges.size() == 1) {
    stream = &file[idat_ranges[0].first];
  } else {
    idat.reserve(idat_bytes);
    for (const auto& [at, n] : idat_ranges) idat.insert(idat.end(), &file[at], &file[at] + n);
    stream = idat.data();
  }
  std::vector<uint8_t> filtered(filtered_bytes);
  size_t produced = 0;
  const libdeflate_result r =
      libdeflate_zlib_decompress(ThreadDecompressor(), stream, idat_bytes, filtered.data(), filtered_bytes, &produced);
  if (r != LIBDEFLATE_SUCCESS || produced != filtered_bytes) return PngDecode::kCorrupt;

  cv::Mat image(int(height), int(width), depth == 16 ? CV_16UC1 : CV_8UC1);
  std::vector<uint8_t> zeros(row_bytes, 0);
  const uint8_t* prior = zeros.data();
  for (size_t y = 0; y < height; ++y) {
    uint8_t* row = &filtered[y * (row_bytes + 1)];
    const bool ok = bpp == 1 ? Unfilter<1>(row[0], row + 1, prior, row_bytes) : Unfilter<2>(row[0], row + 1, prior, row_bytes);
    if (!ok) return PngDecode::kCorrupt;
    prior = row + 1;
  }
  for (size_t y = 0; y < height; ++y) {
    const uint8_t* row = &filtered[y * (row_bytes + 1) + 1];
    if (depth == 8) {
      std::memcpy(image.ptr<uint8_t>(int(y)), row, row_bytes);
    } else {
      uint16_t* o = image.ptr<uint16_t>(int(y));
      for (size_t x = 0; x < width; ++x) o[x] = uint16_t((uint16_t(row[2 * x]) << 8) | row[2 * x + 1]);
    }
  }
  *out = std::move(image);
  return PngDecode::kDecoded;
}

}  // namespace combwatch
