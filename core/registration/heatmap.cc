#include "core/registration/heatmap.h"

#include <cmath>
#include <cstdint>
#include <exception>
#include <filesystem>
#include <mutex>
#include <sstream>
#include <system_error>
#include <utility>

#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

namespace combwatch {
namespace {

std::string FramePath(const Scan& scan, size_t k, const char* folder) {
  if (k >= scan.frames.size()) return (scan.dir / folder).string();
  return (scan.dir / folder / scan.frames[k].file).string();
}

// cv::Exception::what() spans lines and carries OpenCV's own source path; the
// description alone is what an operator needs.
std::string OneLine(std::string text) {
  for (char& c : text) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  while (!text.empty() && text.back() == ' ') text.pop_back();
  return text;
}

std::string Describe(const cv::Exception& e) {
  std::string what = e.err.empty() ? std::string(e.what()) : e.err;
  if (!e.func.empty()) what += " (in " + e.func + ")";
  return OneLine(what);
}

std::string ShapeString(const cv::Mat& blob) {
  std::ostringstream out;
  for (int i = 0; i < blob.dims; ++i) out << (i ? "x" : "") << blob.size[i];
  if (blob.dims == 0) out << "empty";
  return out.str();
}

// 16-bit frames keep their upper byte (v >> 8), so the network always sees the
// 8-bit range its input_scale is defined for.
cv::Mat To8Bit(const cv::Mat& image) {
  if (image.depth() == CV_8U) return image;
  cv::Mat out(image.size(), CV_8UC1);
  for (int y = 0; y < image.rows; ++y) {
    const uint16_t* src = image.ptr<uint16_t>(y);
    uint8_t* dst = out.ptr<uint8_t>(y);
    for (int x = 0; x < image.cols; ++x) dst[x] = static_cast<uint8_t>(src[x] >> 8);
  }
  return out;
}

}  // namespace

// ---------------------------------------------------------------------------
// ScanHeatmapProvider

Result<cv::Mat> ScanHeatmapProvider::Heatmap(const Scan& scan, size_t k, const cv::Mat& image) const {
  if (k >= scan.frames.size()) {
    return Error::At(scan.dir.string(), 0,
                     "frame " + std::to_string(k) + " out of range (scan has " +
                         std::to_string(scan.frames.size()) + " frames)");
  }
  if (!scan.has_heatmaps) {
    return Error::At((scan.dir / "heatmaps").string(), 0,
                     "scan has no heatmaps/ directory (use an ONNX detector or no heatmaps)");
  }
  Result<cv::Mat> heatmap = LoadHeatmap(scan, k);
  if (!heatmap.ok()) return heatmap.error();
  const cv::Mat& map = heatmap.value();
  if (map.type() != CV_8UC1) {
    return Error::At(FramePath(scan, k, "heatmaps"), 0, "heatmap is not 8-bit single-channel");
  }
  // An empty `image` means the caller did not decode the frame; LoadHeatmap
  // has then already checked the heatmap against the scan's image size.
  if (!image.empty() && map.size() != image.size()) {
    return Error::At(FramePath(scan, k, "heatmaps"), 0,
                     "heatmap is " + std::to_string(map.cols) + "x" + std::to_string(map.rows) +
                         ", frame is " + std::to_string(image.cols) + "x" + std::to_string(image.rows));
  }
  return std::move(heatmap).value();
}

// ---------------------------------------------------------------------------
// OnnxHeatmapProvider

bool OnnxHeatmapOptions::IsValid(std::string* error) const {
  std::string message;
  if (model_path.empty()) {
    message = "model_path must name an .onnx file";
  } else if (input_width < 0 || input_height < 0 || ((input_width == 0) != (input_height == 0))) {
    message = "input_width and input_height must both be 0 (image size) or both > 0, got " +
              std::to_string(input_width) + "x" + std::to_string(input_height);
  } else if (!std::isfinite(input_scale) || input_scale == 0.0) {
    message = "input_scale must be finite and non-zero";
  } else if (!std::isfinite(input_mean)) {
    message = "input_mean must be finite";
  }
  if (message.empty()) return true;
  if (error != nullptr) *error = "OnnxHeatmapOptions: " + message;
  return false;
}

struct OnnxHeatmapProvider::Impl {
  OnnxHeatmapOptions options;
  // cv::dnn::Net::forward is not thread-safe (the net keeps its input and
  // intermediate blobs as state), so setInput + forward + copying the output
  // happen under `forward_mutex`. Pre- and post-processing run unlocked.
  // Mutated from the const Run(): the provider is logically const.
  cv::dnn::Net net;
  std::mutex forward_mutex;
};

OnnxHeatmapProvider::OnnxHeatmapProvider(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
OnnxHeatmapProvider::~OnnxHeatmapProvider() = default;

Result<std::unique_ptr<OnnxHeatmapProvider>> OnnxHeatmapProvider::Create(const OnnxHeatmapOptions& options) {
  std::string invalid;
  if (!options.IsValid(&invalid)) return Error{invalid};
  namespace fs = std::filesystem;
  std::error_code ec;
  if (!fs::is_regular_file(options.model_path, ec)) {
    return Error::At(options.model_path, 0, "ONNX model not found or not a regular file");
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  try {
    impl->net = cv::dnn::readNetFromONNX(options.model_path);
    if (impl->net.empty()) return Error::At(options.model_path, 0, "OpenCV DNN loaded an empty network");
    impl->net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
    impl->net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
  } catch (const cv::Exception& e) {
    return Error::At(options.model_path, 0, "cannot load ONNX model: " + Describe(e));
  } catch (const std::exception& e) {
    return Error::At(options.model_path, 0, "cannot load ONNX model: " + OneLine(e.what()));
  }
  return std::unique_ptr<OnnxHeatmapProvider>(new OnnxHeatmapProvider(std::move(impl)));
}

Result<cv::Mat> OnnxHeatmapProvider::Heatmap(const Scan& scan, size_t k, const cv::Mat& image) const {
  Result<cv::Mat> heatmap = Run(image);
  if (!heatmap.ok()) return Error::At(FramePath(scan, k, "frames"), 0, heatmap.error().message);
  return heatmap;
}

Result<cv::Mat> OnnxHeatmapProvider::Run(const cv::Mat& image) const {
  const OnnxHeatmapOptions& options = impl_->options;
  const std::string& model = options.model_path;
  if (image.empty()) return Error::At(model, 0, "empty input image");
  if (image.type() != CV_8UC1 && image.type() != CV_16UC1) {
    return Error::At(model, 0, "input image must be CV_8UC1 or CV_16UC1");
  }
  try {
    cv::Mat frame8 = To8Bit(image);
    const bool resize = options.input_width > 0 &&
                        (options.input_width != image.cols || options.input_height != image.rows);
    if (resize) {
      const cv::Size net_size(options.input_width, options.input_height);
      // INTER_AREA averages when shrinking (no aliasing of comb texture);
      // bilinear when the network wants more pixels than the frame has.
      const bool shrinking = net_size.width <= image.cols && net_size.height <= image.rows;
      cv::Mat resized;
      cv::resize(frame8, resized, net_size, 0, 0, shrinking ? cv::INTER_AREA : cv::INTER_LINEAR);
      frame8 = resized;
    }
    // x = v * input_scale - input_mean, as OnnxHeatmapOptions states. Scaling
    // here rather than in blobFromImage, which subtracts its mean first.
    cv::Mat input;
    frame8.convertTo(input, CV_32F, options.input_scale, -options.input_mean);
    const cv::Mat blob = cv::dnn::blobFromImage(input, 1.0, cv::Size(), cv::Scalar(), false, false, CV_32F);

    const int net_h = frame8.rows, net_w = frame8.cols;
    cv::Mat output;  // net_h x net_w CV_32F, owned
    {
      std::lock_guard<std::mutex> lock(impl_->forward_mutex);
      impl_->net.setInput(blob);
      cv::Mat raw = impl_->net.forward();
      const bool shape_ok =
          raw.type() == CV_32F &&
          ((raw.dims == 4 && raw.size[0] == 1 && raw.size[1] == 1 && raw.size[2] == net_h && raw.size[3] == net_w) ||
           (raw.dims == 3 && raw.size[0] == 1 && raw.size[1] == net_h && raw.size[2] == net_w));
      if (!shape_ok) {
        return Error::At(model, 0,
                         "unexpected network output " + ShapeString(raw) + " (type " + std::to_string(raw.type()) +
                             ") for input 1x1x" + std::to_string(net_h) + "x" + std::to_string(net_w) +
                             "; expected float 1x1x" + std::to_string(net_h) + "x" + std::to_string(net_w) +
                             " or 1x" + std::to_string(net_h) + "x" + std::to_string(net_w));
      }
      // The output may alias the net's internal buffers: copy before unlocking.
      cv::Mat(net_h, net_w, CV_32F, raw.ptr<float>()).copyTo(output);
    }

    if (options.output_is_logit) {
      // sigmoid(x) = 1 / (1 + exp(-x)); exp overflow gives inf and thus 0.
      cv::Mat e;
      cv::exp(-output, e);
      cv::divide(1.0, 1.0 + e, output);
    }
    cv::patchNaNs(output, 0.0);
    output = cv::min(cv::max(output, 0.0), 1.0);
    if (resize) {
      cv::Mat back;
      cv::resize(output, back, image.size(), 0, 0, cv::INTER_LINEAR);
      output = back;
    }
    cv::Mat heatmap;
    output.convertTo(heatmap, CV_8UC1, 255.0);
    return heatmap;
  } catch (const cv::Exception& e) {
    return Error::At(model, 0, "ONNX inference failed: " + Describe(e));
  } catch (const std::exception& e) {
    return Error::At(model, 0, "ONNX inference failed: " + OneLine(e.what()));
  }
}

}  // namespace combwatch
