// Private to core/scan: reads the size and sample layout of a PNG or TIFF
// file from its header alone, so that LoadFrameImage can reject a file before
// a decoder allocates anything for it.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>

#include "core/result.h"

namespace combwatch::scan_detail {

struct ImageHeader {
  enum class Format { kPng, kTiff };
  Format format = Format::kPng;
  int64_t width = 0;
  int64_t height = 0;
  int bits_per_sample = 0;
  int samples_per_pixel = 0;  // PNG: 1 for colour type 0, other types report their channel count
  int png_colour_type = -1;   // PNG only
};

// Errors name `display_name` (the path shown to the operator). A file that is
// not regular or larger than `max_file_bytes` is refused unread.
Result<ImageHeader> ProbeImageHeader(const std::filesystem::path& path, const std::string& display_name,
                                     uint64_t max_file_bytes);

}  // namespace combwatch::scan_detail
