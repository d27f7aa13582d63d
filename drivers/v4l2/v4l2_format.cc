#include "drivers/v4l2/v4l2_format.h"

#include <linux/videodev2.h>

#include <cstring>
#include <ctime>

namespace combwatch::drivers {

uint32_t FourCc(V4l2PixelFormat format) {
  return format == V4l2PixelFormat::kY16 ? V4L2_PIX_FMT_Y16 : V4L2_PIX_FMT_GREY;
}

int BytesPerPixel(V4l2PixelFormat format) { return format == V4l2PixelFormat::kY16 ? 2 : 1; }

std::string FourCcToString(uint32_t fourcc) {
  std::string s(4, ' ');
  for (int i = 0; i < 4; ++i) {
    const char c = static_cast<char>((fourcc >> (8 * i)) & 0xFF);
    s[i] = (c >= 32 && c < 127) ? c : '?';
  }
  return s;
}

Result<cv::Mat> ConvertV4l2Buffer(const uint8_t* data, size_t bytes_used, V4l2PixelFormat format, int width,
                                  int height, int bytes_per_line) {
  const int bpp = BytesPerPixel(format);
  if (width <= 0 || height <= 0) return Error{"v4l2: bad frame size " + std::to_string(width) + "x" + std::to_string(height)};
  const size_t row_bytes = static_cast<size_t>(width) * bpp;
  if (bytes_per_line == 0) bytes_per_line = static_cast<int>(row_bytes);  // drivers may leave it 0
  if (bytes_per_line < 0 || static_cast<size_t>(bytes_per_line) < row_bytes)
    return Error{"v4l2: bytesperline " + std::to_string(bytes_per_line) + " is less than width x " +
                 std::to_string(bpp) + " = " + std::to_string(row_bytes)};
  // The last row need not carry its padding.
  const size_t needed = static_cast<size_t>(bytes_per_line) * (height - 1) + row_bytes;
  if (data == nullptr || bytes_used < needed)
    return Error{"v4l2: buffer holds " + std::to_string(bytes_used) + " bytes, a " + std::to_string(width) + "x" +
                 std::to_string(height) + " " + FourCcToString(FourCc(format)) + " frame needs " +
                 std::to_string(needed)};
  cv::Mat image(height, width, format == V4l2PixelFormat::kY16 ? CV_16UC1 : CV_8UC1);
  for (int y = 0; y < height; ++y) {
    const uint8_t* src = data + static_cast<size_t>(y) * bytes_per_line;
    if (format == V4l2PixelFormat::kGrey) {
      std::memcpy(image.ptr<uint8_t>(y), src, row_bytes);
    } else {
      // Y16 is little-endian by definition, whatever the host.
      uint16_t* dst = image.ptr<uint16_t>(y);
      for (int x = 0; x < width; ++x)
        dst[x] = static_cast<uint16_t>(src[2 * x] | (static_cast<uint16_t>(src[2 * x + 1]) << 8));
    }
  }
  return image;
}

ClockOffset ClockOffset::Now() {
  timespec mono{}, real{};
  ::clock_gettime(CLOCK_MONOTONIC, &mono);
  ::clock_gettime(CLOCK_REALTIME, &real);
  ClockOffset o;
  o.realtime_minus_monotonic_ns = (static_cast<int64_t>(real.tv_sec) - mono.tv_sec) * 1000000000 +
                                  (static_cast<int64_t>(real.tv_nsec) - mono.tv_nsec);
  return o;
}

int64_t V4l2BufferTimeToSystemNs(int64_t timestamp_sec, int64_t timestamp_usec, uint32_t buffer_flags,
                                 const ClockOffset& offset, int64_t receive_realtime_ns) {
  const uint32_t type = buffer_flags & V4L2_BUF_FLAG_TIMESTAMP_MASK;
  if (type != V4L2_BUF_FLAG_TIMESTAMP_MONOTONIC || (timestamp_sec == 0 && timestamp_usec == 0))
    return receive_realtime_ns;
  return timestamp_sec * 1000000000 + timestamp_usec * 1000 + offset.realtime_minus_monotonic_ns;
}

}  // namespace combwatch::drivers
