// The device-independent half of the V4L2 driver: pixel-format conversion and
// buffer timestamps. Unit-tested without a /dev/video device.
//
// GREY is one byte per pixel, Y16 two (little-endian, as V4L2 defines it);
// rows are `bytes_per_line` apart (>= width * bytes per pixel, as the driver
// reports in v4l2_pix_format). The result owns its pixels.
//
// Buffer timestamps: drivers stamp buffers on CLOCK_MONOTONIC
// (V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC) and our positions live on the system
// clock (CLOCK_REALTIME), so the offset between the two, sampled once per
// Grab, converts them. A buffer without a monotonic timestamp (unknown or
// copied timestamps) gets the receive time instead.
#pragma once

#include <cstddef>
#include <cstdint>
#include <string>

#include <opencv2/core.hpp>

#include "core/result.h"

namespace combwatch::drivers {

enum class V4l2PixelFormat { kGrey, kY16 };

uint32_t FourCc(V4l2PixelFormat format);       // V4L2_PIX_FMT_GREY / V4L2_PIX_FMT_Y16
int BytesPerPixel(V4l2PixelFormat format);     // 1 / 2
std::string FourCcToString(uint32_t fourcc);   // "GREY", "Y16 "

// Copies one dequeued buffer into CV_8UC1 (GREY) or CV_16UC1 (Y16). Error
// when the geometry is impossible or `bytes_used` is too short for it.
Result<cv::Mat> ConvertV4l2Buffer(const uint8_t* data, size_t bytes_used, V4l2PixelFormat format,
                                  int width, int height, int bytes_per_line);

// Offset to add to a CLOCK_MONOTONIC time to get CLOCK_REALTIME, from two
// readings taken back to back.
struct ClockOffset {
  int64_t realtime_minus_monotonic_ns = 0;
  static ClockOffset Now();
};

// The system-clock time of a buffer: `buffer_flags` is v4l2_buffer.flags,
// `timestamp_sec/usec` its timeval, `receive_realtime_ns` the fallback.
int64_t V4l2BufferTimeToSystemNs(int64_t timestamp_sec, int64_t timestamp_usec, uint32_t buffer_flags,
                                 const ClockOffset& offset, int64_t receive_realtime_ns);

}  // namespace combwatch::drivers
