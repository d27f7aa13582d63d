#include "drivers/v4l2/v4l2_camera.h"

#include <fcntl.h>
#include <linux/videodev2.h>
#include <poll.h>
#include <sys/ioctl.h>
#include <sys/mman.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <ctime>

#include "core/clock.h"

namespace combwatch::drivers {

bool V4l2Options::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = "v4l2: " + what;
    return false;
  };
  if (device.empty()) return fail("device is empty");
  if (width < 0 || height < 0 || width > 65535 || height > 65535) return fail("width/height must be in [0, 65535]");
  if ((width == 0) != (height == 0)) return fail("set both width and height, or neither");
  if (n_buffers < 2 || n_buffers > 32) return fail("n_buffers must be in [2, 32]");
  return true;
}

namespace {

int Ioctl(int fd, unsigned long request, void* arg) {
  int r;
  do {
    r = ::ioctl(fd, request, arg);
  } while (r < 0 && errno == EINTR);
  return r;
}

class V4l2Camera : public FrameSource {
 public:
  explicit V4l2Camera(V4l2Options options) : options_(std::move(options)) {}
  ~V4l2Camera() override { Close(); }

  std::string Name() const override { return "v4l2"; }

  Status Open() override {
    Close();
    auto fail = [&](const std::string& call) {
      const int err = errno;
      Close();
      return Error{options_.device + ": " + call + ": " + std::strerror(err)};
    };
    fd_ = ::open(options_.device.c_str(), O_RDWR | O_NONBLOCK | O_CLOEXEC);
    if (fd_ < 0) return fail("open");
    v4l2_capability cap{};
    if (Ioctl(fd_, VIDIOC_QUERYCAP, &cap) < 0) return fail("VIDIOC_QUERYCAP");
    const uint32_t caps = (cap.capabilities & V4L2_CAP_DEVICE_CAPS) ? cap.device_caps : cap.capabilities;
    if (!(caps & V4L2_CAP_VIDEO_CAPTURE) || !(caps & V4L2_CAP_STREAMING)) {
      Close();
      return Error{options_.device + ": not a streaming video capture device"};
    }
    v4l2_format fmt{};
    fmt.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Ioctl(fd_, VIDIOC_G_FMT, &fmt) < 0) return fail("VIDIOC_G_FMT");
    if (options_.width > 0) {
      fmt.fmt.pix.width = static_cast<uint32_t>(options_.width);
      fmt.fmt.pix.height = static_cast<uint32_t>(options_.height);
    }
    fmt.fmt.pix.pixelformat = FourCc(options_.pixel_format);
    fmt.fmt.pix.field = V4L2_FIELD_NONE;
    if (Ioctl(fd_, VIDIOC_S_FMT, &fmt) < 0) return fail("VIDIOC_S_FMT " + FourCcToString(FourCc(options_.pixel_format)));
    if (fmt.fmt.pix.pixelformat != FourCc(options_.pixel_format)) {
      const std::string got = FourCcToString(fmt.fmt.pix.pixelformat);
      Close();
      return Error{options_.device + ": does not offer " + FourCcToString(FourCc(options_.pixel_format)) +
                   " (driver chose " + got + ")"};
    }
    width_ = static_cast<int>(fmt.fmt.pix.width);
    height_ = static_cast<int>(fmt.fmt.pix.height);
    bytes_per_line_ = static_cast<int>(fmt.fmt.pix.bytesperline);

    v4l2_requestbuffers req{};
    req.count = static_cast<uint32_t>(options_.n_buffers);
    req.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    req.memory = V4L2_MEMORY_MMAP;
    if (Ioctl(fd_, VIDIOC_REQBUFS, &req) < 0) return fail("VIDIOC_REQBUFS");
    if (req.count < 2) {
      Close();
      return Error{options_.device + ": driver granted only " + std::to_string(req.count) + " buffer(s)"};
    }
    for (uint32_t i = 0; i < req.count; ++i) {
      v4l2_buffer buf{};
      buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      buf.memory = V4L2_MEMORY_MMAP;
      buf.index = i;
      if (Ioctl(fd_, VIDIOC_QUERYBUF, &buf) < 0) return fail("VIDIOC_QUERYBUF");
      void* p = ::mmap(nullptr, buf.length, PROT_READ | PROT_WRITE, MAP_SHARED, fd_, buf.m.offset);
      if (p == MAP_FAILED) return fail("mmap");
      buffers_.push_back({p, buf.length});
      if (Ioctl(fd_, VIDIOC_QBUF, &buf) < 0) return fail("VIDIOC_QBUF");
    }
    int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    if (Ioctl(fd_, VIDIOC_STREAMON, &type) < 0) return fail("VIDIOC_STREAMON");
    streaming_ = true;
    if (opened_once_) ++stats_.reconnects;
    opened_once_ = true;
    return Status::Ok();
  }

  void Close() override {
    if (fd_ >= 0 && streaming_) {
      int type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
      Ioctl(fd_, VIDIOC_STREAMOFF, &type);
    }
    streaming_ = false;
    for (const auto& b : buffers_) ::munmap(b.start, b.length);
    buffers_.clear();
    if (fd_ >= 0) ::close(fd_);
    fd_ = -1;
  }

  Result<std::optional<CameraFrame>> Grab(int timeout_ms) override {
    if (fd_ < 0) return Error{options_.device + ": Grab before Open"};
    pollfd p{fd_, POLLIN, 0};
    int r;
    do {
      r = ::poll(&p, 1, timeout_ms);
    } while (r < 0 && errno == EINTR);
    if (r < 0) return Error{options_.device + ": poll: " + std::strerror(errno)};
    if (r == 0) {
      ++stats_.timeouts;
      return std::optional<CameraFrame>();
    }
    if (p.revents & (POLLERR | POLLHUP | POLLNVAL)) return Error{options_.device + ": device error or unplugged"};
    v4l2_buffer buf{};
    buf.type = V4L2_BUF_TYPE_VIDEO_CAPTURE;
    buf.memory = V4L2_MEMORY_MMAP;
    if (Ioctl(fd_, VIDIOC_DQBUF, &buf) < 0) {
      if (errno == EAGAIN) {
        ++stats_.timeouts;
        return std::optional<CameraFrame>();
      }
      return Error{options_.device + ": VIDIOC_DQBUF: " + std::strerror(errno)};
    }
    const int64_t received = RealtimeNowNs();
    const ClockOffset offset = ClockOffset::Now();
    std::optional<CameraFrame> frame;
    if (buf.flags & V4L2_BUF_FLAG_ERROR) {
      ++stats_.incomplete;
    } else if (buf.index >= buffers_.size()) {
      ++stats_.wrong_format;
    } else {
      auto image = ConvertV4l2Buffer(static_cast<const uint8_t*>(buffers_[buf.index].start), buf.bytesused,
                                     options_.pixel_format, width_, height_, bytes_per_line_);
      if (!image.ok()) {
        ++stats_.wrong_format;
      } else {
        frame.emplace();
        frame->image = std::move(*image);
        frame->timestamp_ns =
            V4l2BufferTimeToSystemNs(buf.timestamp.tv_sec, buf.timestamp.tv_usec, buf.flags, offset, received);
        frame->frame_id = buf.sequence;
        ++stats_.frames;
      }
    }
    if (Ioctl(fd_, VIDIOC_QBUF, &buf) < 0) return Error{options_.device + ": VIDIOC_QBUF: " + std::strerror(errno)};
    return frame;
  }

  CameraStats Stats() const override { return stats_; }

 private:
  struct Mapped {
    void* start;
    size_t length;
  };
  V4l2Options options_;
  int fd_ = -1;
  bool streaming_ = false, opened_once_ = false;
  std::vector<Mapped> buffers_;
  int width_ = 0, height_ = 0, bytes_per_line_ = 0;
  CameraStats stats_;
};

}  // namespace

std::unique_ptr<FrameSource> MakeV4l2Camera(const V4l2Options& options) {
  return std::make_unique<V4l2Camera>(options);
}

}  // namespace combwatch::drivers
