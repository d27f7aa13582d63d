// Where bee-confidence heatmaps come from. One interface, three answers:
//  - ScanHeatmapProvider: the scan's own heatmaps/ folder (the simulator and
//    an offline detector write it);
//  - OnnxHeatmapProvider: a segmentation network run through OpenCV DNN;
//  - none at all: the KLT then falls back to its model-free robust weighting
//    of photometric residuals (KltOptions::robust), which needs no detector.
#pragma once

#include <memory>
#include <string>

#include <opencv2/core.hpp>

#include "core/result.h"
#include "core/scan/scan.h"

namespace combwatch {

class HeatmapProvider {
 public:
  virtual ~HeatmapProvider() = default;
  // Heatmap (CV_8UC1, same size as `image`, 255 = bee) for frames[k] of `scan`.
  // `image` is the decoded frame (CV_8UC1 or CV_16UC1). Must be thread-safe.
  virtual Result<cv::Mat> Heatmap(const Scan& scan, size_t k, const cv::Mat& image) const = 0;
  virtual std::string name() const = 0;
};

class ScanHeatmapProvider final : public HeatmapProvider {
 public:
  Result<cv::Mat> Heatmap(const Scan& scan, size_t k, const cv::Mat& image) const override;
  std::string name() const override { return "scan"; }
};

struct OnnxHeatmapOptions {
  std::string model_path;   // .onnx file; input 1x1xHxW float, output 1x1xHxW (or 1xHxW) bee probability or logit
  int input_width = 0;      // 0: run at the image's own size (the model must be fully convolutional)
  int input_height = 0;
  double input_scale = 1.0 / 255.0;  // applied to 8-bit values (16-bit input is first scaled to 8-bit)
  double input_mean = 0.0;           // subtracted after scaling
  bool output_is_logit = false;      // apply a sigmoid to the output
  bool IsValid(std::string* error) const;
};

class OnnxHeatmapProvider final : public HeatmapProvider {
 public:
  // Loads the network; an error names the file and what OpenCV said.
  static Result<std::unique_ptr<OnnxHeatmapProvider>> Create(const OnnxHeatmapOptions& options);
  ~OnnxHeatmapProvider() override;
  Result<cv::Mat> Heatmap(const Scan& scan, size_t k, const cv::Mat& image) const override;
  // The same, independent of a scan (used by the provider above and by tests).
  Result<cv::Mat> Run(const cv::Mat& image) const;
  std::string name() const override { return "onnx"; }

 private:
  struct Impl;
  explicit OnnxHeatmapProvider(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace combwatch
