// A fast decoder for the PNGs a scan's frames are (SCAN_FORMAT.md: single-
// channel, 8 or 16 bit), on libdeflate instead of libpng + zlib.
//
// Decoding a 1920x1080 sim frame took 15.4 ms through OpenCV's imdecode
// (libpng); inflating its image data with zlib alone takes 8.5 ms and with
// libdeflate 5.0 ms, and libpng spends the rest on per-row callbacks
// (bench/prepare_bench). This decoder takes the whole file in memory,
// checks every chunk's CRC, inflates the image data in one call (which
// checks the zlib stream's Adler-32 and its exact length) and reverses the
// row filters in place.
//
// It handles only what it can check completely: grayscale (colour type 0),
// bit depth 8 or 16, not interlaced, no transparency chunk. For anything
// else it answers kUnsupported, and for a file that breaks the format it
// answers kCorrupt; either way the caller decodes the file with OpenCV as
// before, so errors keep their wording and the rare formats keep working.
#pragma once

#include <cstddef>
#include <cstdint>
#include <span>

#include <opencv2/core.hpp>

namespace combwatch {

enum class PngDecode { kDecoded, kUnsupported, kCorrupt };

// On kDecoded, *out is CV_8UC1 or CV_16UC1 (host byte order), as
// cv::imdecode(..., IMREAD_UNCHANGED) gives for the same file.
PngDecode DecodeGrayPng(std::span<const uint8_t> file, cv::Mat* out);

}  // namespace combwatch
