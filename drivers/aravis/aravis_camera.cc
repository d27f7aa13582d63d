#include "drivers/aravis/aravis_camera.h"

#include <arv.h>

#include <atomic>
#include <cstring>
#include <ctime>
#include <mutex>
#include <thread>

#include "core/clock.h"

namespace combwatch::drivers {

const char* ToString(AravisOptions::PixelFormat format) {
  return format == AravisOptions::PixelFormat::kMono16 ? "mono16" : "mono8";
}

const char* ToString(AravisOptions::TriggerMode mode) {
  switch (mode) {
    case AravisOptions::TriggerMode::kSoftware: return "software";
    case AravisOptions::TriggerMode::kHardware: return "hardware";
    case AravisOptions::TriggerMode::kFreeRun: break;
  }
  return "free-run";
}

bool ParsePixelFormat(const std::string& text, AravisOptions::PixelFormat* format) {
  if (text == "mono8") *format = AravisOptions::PixelFormat::kMono8;
  else if (text == "mono16") *format = AravisOptions::PixelFormat::kMono16;
  else return false;
  return true;
}

bool ParseTriggerMode(const std::string& text, AravisOptions::TriggerMode* mode) {
  if (text == "free-run") *mode = AravisOptions::TriggerMode::kFreeRun;
  else if (text == "software") *mode = AravisOptions::TriggerMode::kSoftware;
  else if (text == "hardware") *mode = AravisOptions::TriggerMode::kHardware;
  else return false;
  return true;
}

bool AravisOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = "aravis: " + what;
    return false;
  };
  if (region_x < 0 || region_y < 0 || region_width < 0 || region_height < 0)
    return fail("region offsets and sizes must not be negative");
  if ((region_width == 0) != (region_height == 0)) return fail("set both region_width and region_height, or neither");
  if (exposure_us > 60e6) return fail("exposure_us above 60 s");
  if (gain_db > 100) return fail("gain_db above 100 dB");
  if (frame_rate_hz < 0 || frame_rate_hz > 10000) return fail("frame_rate_hz must be in [0, 10000]");
  if (trigger == TriggerMode::kHardware && trigger_source.empty()) return fail("hardware trigger needs trigger_source");
  if (packet_size_bytes != 0 && (packet_size_bytes < 576 || packet_size_bytes > 16384))
    return fail("packet_size_bytes must be 0 (negotiate) or in [576, 16384]");
  if (socket_buffer_bytes < 0) return fail("socket_buffer_bytes must be 0 (automatic) or positive");
  if (n_buffers < 2 || n_buffers > 256) return fail("n_buffers must be in [2, 256]");
  return true;
}

void EnableAravisFakeInterface(const std::string& genicam_xml_file) {
  if (!genicam_xml_file.empty()) arv_set_fake_camera_genicam_filename(genicam_xml_file.c_str());
  arv_enable_interface("Fake");
}

namespace {

// Takes a GError into a message and frees it.
std::string Take(GError*& error) {
  std::string m = error && error->message ? error->message : "unknown error";
  g_clear_error(&error);
  return m;
}

class AravisCamera : public FrameSource {
 public:
  explicit AravisCamera(AravisOptions options) : options_(std::move(options)) {}
  ~AravisCamera() override { Close(); }
  AravisCamera(const AravisCamera&) = delete;
  AravisCamera& operator=(const AravisCamera&) = delete;

  std::string Name() const override { return "aravis"; }

  Status Open() override {
    Close();
    if (std::string error; !options_.IsValid(&error)) return Error{error};
    const std::string who = "aravis " + (options_.device_id.empty() ? std::string("(first device)") : options_.device_id);
    GError* error = nullptr;
    auto fail = [&](const std::string& step) {
      std::string m = who + ": " + step + ": " + Take(error);
      Close();
      return Error{m};
    };
    camera_ = arv_camera_new(options_.device_id.empty() ? nullptr : options_.device_id.c_str(), &error);
    if (!camera_) return fail("cannot open the device");
    control_lost_ = false;
    // Aravis emits control-lost from its heartbeat thread: only set a flag,
    // Grab (on the acquisition thread) turns it into an Error.
    ArvDevice* device = arv_camera_get_device(camera_);
    control_lost_handler_ =
        g_signal_connect(device, "control-lost", G_CALLBACK(+[](ArvDevice*, gpointer self) {
                           static_cast<AravisCamera*>(self)->control_lost_.store(true);
                         }),
                         this);

    arv_camera_set_pixel_format(camera_, options_.pixel_format == AravisOptions::PixelFormat::kMono16
                                             ? ARV_PIXEL_FORMAT_MONO_16
                                             : ARV_PIXEL_FORMAT_MONO_8,
                                &error);
    if (error) return fail(std::string("PixelFormat ") + ToString(options_.pixel_format));
    int width = options_.region_width, height = options_.region_height;
    if (width == 0) {
      arv_camera_get_width_bounds(camera_, nullptr, &width, &error);
      if (!error) arv_camera_get_height_bounds(camera_, nullptr, &height, &error);
      if (error) return fail("reading the sensor size");
    }
    arv_camera_set_region(camera_, options_.region_x, options_.region_y, width, height, &error);
    if (error) return fail("region " + std::to_string(width) + "x" + std::to_string(height) + "+" +
                           std::to_string(options_.region_x) + "+" + std::to_string(options_.region_y));
    if (options_.exposure_us > 0) {
      if (arv_camera_is_exposure_auto_available(camera_, nullptr)) arv_camera_set_exposure_time_auto(camera_, ARV_AUTO_OFF, nullptr);
      arv_camera_set_exposure_time(camera_, options_.exposure_us, &error);
      if (error) return fail("ExposureTime " + std::to_string(options_.exposure_us) + " us");
    }
    if (options_.gain_db >= 0) {
      if (arv_camera_is_gain_auto_available(camera_, nullptr)) arv_camera_set_gain_auto(camera_, ARV_AUTO_OFF, nullptr);
      arv_camera_set_gain(camera_, options_.gain_db, &error);
      if (error) return fail("Gain " + std::to_string(options_.gain_db) + " dB");
    }
    switch (options_.trigger) {
      case AravisOptions::TriggerMode::kFreeRun:
        arv_camera_clear_triggers(camera_, &error);
        if (error) return fail("clearing triggers");
        if (options_.frame_rate_hz > 0) {
          arv_camera_set_frame_rate(camera_, options_.frame_rate_hz, &error);
          if (error) return fail("AcquisitionFrameRate");
        }
        break;
      case AravisOptions::TriggerMode::kSoftware:
        arv_camera_set_trigger(camera_, "Software", &error);
        if (error) return fail("software trigger");
        break;
      case AravisOptions::TriggerMode::kHardware:
        arv_camera_set_trigger(camera_, options_.trigger_source.c_str(), &error);
        if (error) return fail("hardware trigger on " + options_.trigger_source);
        break;
    }
    width_ = 0, height_ = 0;
    {
      gint x = 0, y = 0;
      arv_camera_get_region(camera_, &x, &y, &width_, &height_, &error);
      if (error) return fail("reading back the region");
    }

    if (arv_camera_is_gv_device(camera_)) {
      if (options_.packet_size_bytes > 0) arv_camera_gv_set_packet_size(camera_, options_.packet_size_bytes, &error);
      else arv_camera_gv_auto_packet_size(camera_, &error);
      if (error) return fail("GevSCPSPacketSize");
      arv_camera_gv_set_stream_options(camera_, options_.use_packet_socket ? ARV_GV_STREAM_OPTION_NONE
                                                                           : ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
    }
    stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &error);
    if (!stream_ && arv_camera_is_gv_device(camera_) && options_.use_packet_socket) {
      // The packet socket needs CAP_NET_RAW; without it, plain UDP sockets.
      g_clear_error(&error);
      arv_camera_gv_set_stream_options(camera_, ARV_GV_STREAM_OPTION_PACKET_SOCKET_DISABLED);
      stream_ = arv_camera_create_stream(camera_, nullptr, nullptr, &error);
    }
    if (!stream_) return fail("cannot create the stream");
    if (ARV_IS_GV_STREAM(stream_)) {
      g_object_set(stream_, "packet-resend",
                   options_.packet_resend ? ARV_GV_STREAM_PACKET_RESEND_ALWAYS : ARV_GV_STREAM_PACKET_RESEND_NEVER,
                   nullptr);
      if (options_.socket_buffer_bytes > 0) {
        g_object_set(stream_, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_FIXED, "socket-buffer-size",
                     gint(options_.socket_buffer_bytes), nullptr);
      } else {
        g_object_set(stream_, "socket-buffer", ARV_GV_STREAM_SOCKET_BUFFER_AUTO, nullptr);
      }
    }
    const guint payload = arv_camera_get_payload(camera_, &error);
    if (error) return fail("PayloadSize");
    for (int i = 0; i < options_.n_buffers; ++i) arv_stream_push_buffer(stream_, arv_buffer_new(payload, nullptr));
    arv_camera_set_acquisition_mode(camera_, ARV_ACQUISITION_MODE_CONTINUOUS, &error);
    if (error) return fail("AcquisitionMode Continuous");
    arv_camera_start_acquisition(camera_, &error);
    if (error) return fail("AcquisitionStart");
    std::lock_guard<std::mutex> lock(mu_);
    if (opened_once_) ++stats_.reconnects;
    opened_once_ = true;
    return Status::Ok();
  }

  void Close() override {
    if (stream_) {
      RefreshStreamStats();
      std::lock_guard<std::mutex> lock(mu_);
      closed_totals_ = stats_;  // the next stream's counters start at zero
      stream_live_ = {};
    }
    if (camera_ && control_lost_handler_) g_signal_handler_disconnect(arv_camera_get_device(camera_), control_lost_handler_);
    if (control_lost_ && (camera_ || stream_)) {
      // A lost device only times out on AcquisitionStop and on releasing
      // control (seconds of GVCP retries): let it go off the caller's thread,
      // so the daemon's reopen does not wait for it.
      std::thread([camera = camera_, stream = stream_] {
        if (stream) g_object_unref(stream);
        if (camera) g_object_unref(camera);
      }).detach();
    } else {
      if (camera_) arv_camera_stop_acquisition(camera_, nullptr);
      if (stream_) g_object_unref(stream_);
      if (camera_) g_object_unref(camera_);
    }
    stream_ = nullptr;
    control_lost_handler_ = 0;
    camera_ = nullptr;
  }

  Result<std::optional<CameraFrame>> Grab(int timeout_ms) override {
    if (!camera_ || !stream_) return Error{"aravis: Grab before Open"};
    if (control_lost_) return Error{"aravis " + options_.device_id + ": control lost (device unplugged or unreachable)"};
    if (options_.trigger == AravisOptions::TriggerMode::kSoftware) {
      GError* error = nullptr;
      arv_camera_software_trigger(camera_, &error);
      if (error) return Error{"aravis " + options_.device_id + ": TriggerSoftware: " + Take(error)};
    }
    ArvBuffer* buffer =
        arv_stream_timeout_pop_buffer(stream_, static_cast<guint64>(timeout_ms > 0 ? timeout_ms : 0) * 1000);
    RefreshStreamStats();
    if (!buffer) {
      if (control_lost_)
        return Error{"aravis " + options_.device_id + ": control lost (device unplugged or unreachable)"};
      Count(&CameraStats::timeouts);
      return std::optional<CameraFrame>();
    }
    std::optional<CameraFrame> frame;
    const ArvBufferStatus status = arv_buffer_get_status(buffer);
    if (status == ARV_BUFFER_STATUS_SUCCESS) {
      frame = Convert(buffer);
    } else if (status == ARV_BUFFER_STATUS_SIZE_MISMATCH) {
      Count(&CameraStats::wrong_format);
    } else {
      Count(&CameraStats::incomplete);  // missing packets, timeout, aborted, ...
    }
    arv_stream_push_buffer(stream_, buffer);
    return frame;
  }

  CameraStats Stats() const override {
    std::lock_guard<std::mutex> lock(mu_);
    return stats_;
  }

 private:
  struct StreamCounters {
    int64_t completed = 0, failures = 0, underruns = 0, resent = 0, missing = 0;
  };

  void Count(int64_t CameraStats::*field) {
    std::lock_guard<std::mutex> lock(mu_);
    ++(stats_.*field);
  }

  std::optional<CameraFrame> Convert(ArvBuffer* buffer) {
    const int w = arv_buffer_get_image_width(buffer);
    const int h = arv_buffer_get_image_height(buffer);
    const ArvPixelFormat format = arv_buffer_get_image_pixel_format(buffer);
    const bool sixteen = options_.pixel_format == AravisOptions::PixelFormat::kMono16;
    const ArvPixelFormat wanted = sixteen ? ARV_PIXEL_FORMAT_MONO_16 : ARV_PIXEL_FORMAT_MONO_8;
    size_t size = 0;
    const void* data = arv_buffer_get_image_data(buffer, &size);
    const size_t needed = static_cast<size_t>(w) * h * (sixteen ? 2 : 1);
    if (format != wanted || w != width_ || h != height_ || !data || size < needed) {
      Count(&CameraStats::wrong_format);
      return std::nullopt;
    }
    CameraFrame frame;
    // GenICam pixel data are little-endian: on this (little-endian) host a copy.
    frame.image = cv::Mat(h, w, sixteen ? CV_16UC1 : CV_8UC1);
    std::memcpy(frame.image.data, data, needed);
    const guint64 system_ns = arv_buffer_get_system_timestamp(buffer);
    frame.timestamp_ns = system_ns ? static_cast<int64_t>(system_ns) : RealtimeNowNs();
    frame.frame_id = arv_buffer_get_frame_id(buffer);
    Count(&CameraStats::frames);
    return frame;
  }

  void RefreshStreamStats() {
    if (!stream_) return;
    guint64 completed = 0, failures = 0, underruns = 0, resent = 0, missing = 0;
    arv_stream_get_statistics(stream_, &completed, &failures, &underruns);
    if (ARV_IS_GV_STREAM(stream_)) arv_gv_stream_get_statistics(ARV_GV_STREAM(stream_), &resent, &missing);
    std::lock_guard<std::mutex> lock(mu_);
    stream_live_ = {static_cast<int64_t>(completed), static_cast<int64_t>(failures), static_cast<int64_t>(underruns),
                    static_cast<int64_t>(resent), static_cast<int64_t>(missing)};
    stats_.stream_completed = closed_totals_.stream_completed + stream_live_.completed;
    stats_.stream_failures = closed_totals_.stream_failures + stream_live_.failures;
    stats_.stream_underruns = closed_totals_.stream_underruns + stream_live_.underruns;
    stats_.resent_packets = closed_totals_.resent_packets + stream_live_.resent;
    stats_.missing_packets = closed_totals_.missing_packets + stream_live_.missing;
  }

  AravisOptions options_;
  ArvCamera* camera_ = nullptr;
  ArvStream* stream_ = nullptr;
  gulong control_lost_handler_ = 0;
  std::atomic<bool> control_lost_{false};
  gint width_ = 0, height_ = 0;

  mutable std::mutex mu_;
  CameraStats stats_;
  CameraStats closed_totals_;  // stream counters of the streams already closed
  StreamCounters stream_live_;
  bool opened_once_ = false;
};

}  // namespace

std::unique_ptr<FrameSource> MakeAravisCamera(const AravisOptions& options) {
  return std::make_unique<AravisCamera>(options);
}

}  // namespace combwatch::drivers
