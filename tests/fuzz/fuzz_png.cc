// Fuzzes the frames' PNG decoder (core/scan/png_decode.h): chunk lengths,
// CRCs, the zlib stream and the row filters all come from the input. An image
// it decodes must equal what OpenCV (libpng) decodes from the same bytes,
// whenever OpenCV decodes them too.
#include <cstdlib>
#include <vector>

#include <opencv2/imgcodecs.hpp>

#include "core/scan/png_decode.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  cv::Mat fast;
  if (combwatch::DecodeGrayPng({data, size}, &fast) != combwatch::PngDecode::kDecoded) return 0;
  if (fast.empty() || fast.channels() != 1) std::abort();
  cv::Mat reference;
  try {
    reference = cv::imdecode(std::vector<uint8_t>(data, data + size), cv::IMREAD_UNCHANGED);
  } catch (const cv::Exception&) {
    return 0;
  }
  if (!reference.empty() &&
      (reference.size() != fast.size() || reference.type() != fast.type() || cv::norm(reference, fast, cv::NORM_INF) != 0))
    std::abort();
  return 0;
}
