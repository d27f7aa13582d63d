// V4l2Camera: a FrameSource over a raw V4L2 capture device (no libv4l).
//
// Open(): open(device, O_RDWR | O_NONBLOCK), VIDIOC_QUERYCAP (capture +
// streaming), VIDIOC_S_FMT with GREY or Y16 at width x height (0 = keep the
// device's current size; the size the driver settles on is what frames have),
// VIDIOC_REQBUFS + mmap of `n_buffers`, QBUF all, STREAMON. Grab(): poll() up
// to the timeout, DQBUF, convert (v4l2_format.h), QBUF. A buffer with
// V4L2_BUF_FLAG_ERROR is counted `incomplete`, one of the wrong length
// `wrong_format`; ENODEV / EIO / POLLERR -> Error (unplugged: reopen).
// Timestamps are converted to the system clock (v4l2_format.h).
#pragma once

#include <memory>
#include <string>

#include "drivers/sources.h"
#include "drivers/v4l2/v4l2_format.h"

namespace combwatch::drivers {

struct V4l2Options {
  std::string device = "/dev/video0";
  V4l2PixelFormat pixel_format = V4l2PixelFormat::kGrey;
  int width = 0, height = 0;  // 0 = the device's current size
  int n_buffers = 4;

  bool IsValid(std::string* error) const;
};

std::unique_ptr<FrameSource> MakeV4l2Camera(const V4l2Options& options);

}  // namespace combwatch::drivers
