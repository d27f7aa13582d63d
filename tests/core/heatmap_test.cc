#include "core/registration/heatmap.h"

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <string>
#include <thread>
#include <vector>

#include <gtest/gtest.h>
#include <opencv2/core.hpp>
#include <opencv2/imgproc.hpp>

#include "tests/tests_common.h"

namespace combwatch {
namespace {
namespace fs = std::filesystem;

constexpr const char* kPython = "/usr/bin/python3";

// The tiny darkness-detector models of scripts/make_tiny_bee_model.py. Each
// output pixel is
//   sigmoid(bias - gain * box_mean_KxK(v * scale - mean))      (zero padding)
// or the bare logit for the --logit model.
enum class TinyModel {
  kSigmoid3x3,  // K = 3, gain 10, bias 5
  kLogit3x3,    // the same without the Sigmoid
  kSigmoid1x1,  // K = 1: a pure function of each pixel's intensity
  kTwoChannel,  // output 1x2xHxW: not a heatmap
};
constexpr double kGain = 10.0;
constexpr double kBias = 5.0;

// Why the models cannot be built here (empty when they can), checked once.
const std::string& PythonOnnxMissing() {
  static const std::string reason = [] {
    std::error_code ec;
    if (!fs::exists(kPython, ec)) return std::string(kPython) + " not found; install python3 (scripts/setup.sh)";
    if (std::system((std::string(kPython) + " -c 'import onnx, numpy' >/dev/null 2>&1").c_str()) != 0) {
      return std::string(kPython) +
             " cannot import onnx/numpy; install python3-onnx python3-numpy (scripts/setup.sh)";
    }
    return std::string();
  }();
  return reason;
}

// Builds the model on first use in this process (ctest runs each test in its
// own process, so only the models a test needs are built). A failing script
// fails the test with its output.
fs::path ModelPath(TinyModel model) {
  struct Variant {
    const char* file;
    const char* args;
  };
  static const Variant kVariants[] = {
      {"sigmoid_3x3.onnx", "--kernel 3 --gain 10 --bias 5"},
      {"logit_3x3.onnx", "--kernel 3 --gain 10 --bias 5 --logit"},
      {"sigmoid_1x1.onnx", "--kernel 1 --gain 10 --bias 5"},
      {"two_channel.onnx", "--out-channels 2"},
  };
  static const fs::path dir = testing::TempDir("heatmap_models");
  const Variant& variant = kVariants[static_cast<int>(model)];
  const fs::path out = dir / variant.file;
  std::error_code ec;
  if (fs::exists(out, ec)) return out;
  const fs::path script = fs::path(COMBWATCH_SOURCE_DIR) / "scripts/make_tiny_bee_model.py";
  const fs::path log = dir / (std::string(variant.file) + ".log");
  const std::string command = std::string(kPython) + " '" + script.string() + "' '" + out.string() + "' " +
                              variant.args + " >'" + log.string() + "' 2>&1";
  if (std::system(command.c_str()) != 0 || !fs::exists(out, ec)) {
    std::ifstream in(log);
    ADD_FAILURE() << command << " failed:\n" << std::string(std::istreambuf_iterator<char>(in), {});
  }
  return out;
}

double Sigmoid(double x) { return 1.0 / (1.0 + std::exp(-x)); }

// What the tiny model plus OnnxHeatmapProvider's post-processing give, as
// bee probability in [0, 1] (CV_64F), computed without OpenCV DNN.
cv::Mat ExpectedProbability(const cv::Mat& image8, int kernel, bool sigmoid, double scale = 1.0 / 255.0,
                            double mean = 0.0) {
  cv::Mat x;
  image8.convertTo(x, CV_64F, scale, -mean);
  const cv::Mat box(kernel, kernel, CV_64F, cv::Scalar(-kGain / (kernel * kernel)));
  cv::Mat logit;
  cv::filter2D(x, logit, CV_64F, box, cv::Point(-1, -1), kBias, cv::BORDER_CONSTANT);
  cv::Mat p(logit.size(), CV_64F);
  for (int y = 0; y < p.rows; ++y)
    for (int c = 0; c < p.cols; ++c) {
      const double l = logit.at<double>(y, c);
      p.at<double>(y, c) = std::clamp(sigmoid ? Sigmoid(l) : l, 0.0, 1.0);
    }
  return p;
}

// Largest |heatmap - 255 p| over the image, in 8-bit steps.
double MaxDeviation(const cv::Mat& heatmap, const cv::Mat& probability) {
  cv::Mat h;
  heatmap.convertTo(h, CV_64F);
  double worst = 0;
  cv::minMaxLoc(cv::abs(h - probability * 255.0), nullptr, &worst);
  return worst;
}

// Gradient from black to white left to right, a dark disc and a white block.
cv::Mat SyntheticComb(cv::Size size) {
  cv::Mat image(size, CV_8UC1);
  for (int y = 0; y < size.height; ++y)
    for (int x = 0; x < size.width; ++x) image.at<uint8_t>(y, x) = static_cast<uint8_t>(255 * x / std::max(1, size.width - 1));
  cv::circle(image, {size.width / 3, size.height / 2}, std::max(1, size.height / 6), cv::Scalar(20), cv::FILLED);
  cv::rectangle(image, cv::Rect(size.width / 2, 0, std::max(1, size.width / 8), std::max(1, size.height / 4)),
                cv::Scalar(240), cv::FILLED);
  return image;
}

std::unique_ptr<OnnxHeatmapProvider> MustCreate(const OnnxHeatmapOptions& options) {
  auto provider = OnnxHeatmapProvider::Create(options);
  EXPECT_TRUE(provider.ok()) << provider.error().message;
  if (!provider.ok()) return nullptr;
  return std::move(provider).value();
}

OnnxHeatmapOptions OptionsFor(const fs::path& model) {
  OnnxHeatmapOptions options;
  options.model_path = model.string();
  return options;
}

class HeatmapOnnx : public ::testing::Test {
 protected:
  void SetUp() override {
    if (!PythonOnnxMissing().empty()) GTEST_SKIP() << PythonOnnxMissing();
  }
};

TEST_F(HeatmapOnnx, DarknessDetectorMatchesAnalyticOutput) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  const cv::Mat image = SyntheticComb({64, 48});
  const Result<cv::Mat> heatmap = provider->Run(image);
  ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
  ASSERT_EQ(heatmap->type(), CV_8UC1);
  ASSERT_EQ(heatmap->size(), image.size());
  EXPECT_LE(MaxDeviation(*heatmap, ExpectedProbability(image, 3, true)), 1.0);
}

TEST_F(HeatmapOnnx, UniformImagesGiveKnownValues) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  // Away from the zero-padded border: sigmoid(5 - 10 v / 255).
  struct Case { int value; int expected; };
  for (const Case c : {Case{0, 253} /* 0.9933 */, Case{128, 126} /* 0.4951 */, Case{255, 2} /* 0.0067 */}) {
    const Result<cv::Mat> heatmap = provider->Run(cv::Mat(16, 16, CV_8UC1, cv::Scalar(c.value)));
    ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
    EXPECT_EQ(heatmap->at<uint8_t>(8, 8), c.expected) << "value " << c.value;
    EXPECT_EQ(cv::countNonZero((*heatmap)(cv::Rect(1, 1, 14, 14)) != c.expected), 0) << "value " << c.value;
  }
}

TEST_F(HeatmapOnnx, ScaleAndMeanAreAppliedInThatOrder) {
  // x = v * scale - mean with the 1x1 model: every intensity 0..255 once.
  cv::Mat ramp(16, 16, CV_8UC1);
  for (int v = 0; v < 256; ++v) ramp.at<uint8_t>(v / 16, v % 16) = static_cast<uint8_t>(v);
  OnnxHeatmapOptions options = OptionsFor(ModelPath(TinyModel::kSigmoid1x1));
  options.input_scale = 2.0 / 255.0;
  options.input_mean = 0.5;
  auto provider = MustCreate(options);
  ASSERT_NE(provider, nullptr);
  const Result<cv::Mat> heatmap = provider->Run(ramp);
  ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
  EXPECT_LE(MaxDeviation(*heatmap, ExpectedProbability(ramp, 1, true, 2.0 / 255.0, 0.5)), 1.0);
  // A monotonic darkness detector: brighter is never more bee.
  for (int v = 1; v < 256; ++v) {
    EXPECT_LE(heatmap->at<uint8_t>(v / 16, v % 16), heatmap->at<uint8_t>((v - 1) / 16, (v - 1) % 16)) << v;
  }
  // 5 - 10 (2 v / 255 - 0.5) = 0 at v = 127.5: 127 is just above one half
  // (0.5098 -> 130), 128 just below (0.4902 -> 125).
  EXPECT_EQ(heatmap->at<uint8_t>(127 / 16, 127 % 16), 130);
  EXPECT_EQ(heatmap->at<uint8_t>(128 / 16, 128 % 16), 125);
}

TEST_F(HeatmapOnnx, SixteenBitInputUsesTheUpperByte) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  const cv::Mat image8 = SyntheticComb({40, 30});
  cv::Mat image16(image8.size(), CV_16UC1);
  for (int y = 0; y < image8.rows; ++y)
    for (int x = 0; x < image8.cols; ++x)
      image16.at<uint16_t>(y, x) = static_cast<uint16_t>(image8.at<uint8_t>(y, x) * 256 + (x * 37 + y * 11) % 256);
  const Result<cv::Mat> from8 = provider->Run(image8);
  const Result<cv::Mat> from16 = provider->Run(image16);
  ASSERT_TRUE(from8.ok()) << from8.error().message;
  ASSERT_TRUE(from16.ok()) << from16.error().message;
  EXPECT_EQ(cv::countNonZero(*from8 != *from16), 0);
}

TEST_F(HeatmapOnnx, OutputSizeEqualsInputSizeForAnySize) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  // The same net, reshaped between runs, larger and smaller again.
  for (const cv::Size size : {cv::Size(64, 48), cv::Size(1, 1), cv::Size(7, 3), cv::Size(101, 33), cv::Size(3, 7),
                              cv::Size(64, 48)}) {
    const cv::Mat image = SyntheticComb(size);
    const Result<cv::Mat> heatmap = provider->Run(image);
    ASSERT_TRUE(heatmap.ok()) << size << ": " << heatmap.error().message;
    EXPECT_EQ(heatmap->type(), CV_8UC1);
    EXPECT_EQ(heatmap->size(), size);
    EXPECT_LE(MaxDeviation(*heatmap, ExpectedProbability(image, 3, true)), 1.0) << size;
  }
}

TEST_F(HeatmapOnnx, LogitModelWithSigmoidOptionMatchesSigmoidModel) {
  OnnxHeatmapOptions options = OptionsFor(ModelPath(TinyModel::kLogit3x3));
  options.output_is_logit = true;
  auto logit = MustCreate(options);
  auto probability = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(logit, nullptr);
  ASSERT_NE(probability, nullptr);
  const cv::Mat image = SyntheticComb({64, 48});
  const Result<cv::Mat> a = logit->Run(image);
  const Result<cv::Mat> b = probability->Run(image);
  ASSERT_TRUE(a.ok()) << a.error().message;
  ASSERT_TRUE(b.ok()) << b.error().message;
  cv::Mat difference;
  cv::absdiff(*a, *b, difference);
  double worst = 0;
  cv::minMaxLoc(difference, nullptr, &worst);
  EXPECT_LE(worst, 1.0);
  EXPECT_LE(MaxDeviation(*a, ExpectedProbability(image, 3, true)), 1.0);
}

TEST_F(HeatmapOnnx, LogitOutputWithoutSigmoidIsClampedToUnitRange) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kLogit3x3)));
  ASSERT_NE(provider, nullptr);
  const cv::Mat image = SyntheticComb({64, 48});
  const Result<cv::Mat> heatmap = provider->Run(image);
  ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
  EXPECT_LE(MaxDeviation(*heatmap, ExpectedProbability(image, 3, false)), 1.0);
  // Black: logit 5 -> 1; white: logit -5 -> 0.
  EXPECT_EQ(provider->Run(cv::Mat(8, 8, CV_8UC1, cv::Scalar(0)))->at<uint8_t>(4, 4), 255);
  EXPECT_EQ(provider->Run(cv::Mat(8, 8, CV_8UC1, cv::Scalar(255)))->at<uint8_t>(4, 4), 0);
}

TEST_F(HeatmapOnnx, ResizesToTheNetworkInputAndBack) {
  OnnxHeatmapOptions options = OptionsFor(ModelPath(TinyModel::kSigmoid3x3));
  options.input_width = 32;
  options.input_height = 24;
  auto provider = MustCreate(options);
  ASSERT_NE(provider, nullptr);

  // A one-pixel checkerboard: at its own size the 3x3 box sees 4/9 or 5/9
  // white and the output alternates 162 / 93; shrunk 4x it is uniform grey
  // and the output is sigmoid(5 - 10 * 0.5) = 0.5 away from the border.
  cv::Mat checker(96, 128, CV_8UC1);
  for (int y = 0; y < checker.rows; ++y)
    for (int x = 0; x < checker.cols; ++x) checker.at<uint8_t>(y, x) = ((x + y) % 2) ? 255 : 0;
  const Result<cv::Mat> heatmap = provider->Run(checker);
  ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
  ASSERT_EQ(heatmap->type(), CV_8UC1);
  ASSERT_EQ(heatmap->size(), checker.size());
  double lo = 0, hi = 0;
  cv::minMaxLoc((*heatmap)(cv::Rect(8, 8, 112, 80)), &lo, &hi);
  EXPECT_NEAR(lo, 127.5, 2.0);
  EXPECT_NEAR(hi, 127.5, 2.0);

  // Stripes of 0, 85, 170, 255, each 32 px wide: the centre of each stripe
  // gets that intensity's analytic value.
  cv::Mat stripes(96, 128, CV_8UC1);
  for (int s = 0; s < 4; ++s) stripes(cv::Rect(32 * s, 0, 32, 96)).setTo(85 * s);
  const Result<cv::Mat> striped = provider->Run(stripes);
  ASSERT_TRUE(striped.ok()) << striped.error().message;
  ASSERT_EQ(striped->size(), stripes.size());
  for (int s = 0; s < 4; ++s) {
    const double expected = 255.0 * Sigmoid(kBias - kGain * (85.0 * s) / 255.0);
    EXPECT_NEAR(striped->at<uint8_t>(48, 32 * s + 16), expected, 1.0) << "stripe " << s;
  }

  // Setting the input size to the image's own size changes nothing.
  options.input_width = 128;
  options.input_height = 96;
  auto same_size = MustCreate(options);
  auto native = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(same_size, nullptr);
  ASSERT_NE(native, nullptr);
  EXPECT_EQ(cv::countNonZero(*same_size->Run(stripes) != *native->Run(stripes)), 0);
}

TEST_F(HeatmapOnnx, ConcurrentRunsMatchSequentialOnes) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  std::vector<cv::Mat> images;
  std::vector<cv::Mat> expected;
  for (int i = 0; i < 4; ++i) {
    images.push_back(SyntheticComb({40 + 9 * i, 30 + 5 * i}));  // sizes differ: the net reshapes
    const Result<cv::Mat> heatmap = provider->Run(images.back());
    ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
    expected.push_back(*heatmap);
  }
  std::vector<int> mismatches(images.size(), 0);
  std::vector<std::thread> threads;
  for (size_t t = 0; t < images.size(); ++t) {
    threads.emplace_back([&, t] {
      for (int round = 0; round < 20; ++round) {
        const Result<cv::Mat> heatmap = provider->Run(images[t]);
        if (!heatmap.ok() || heatmap->size() != expected[t].size() ||
            cv::countNonZero(*heatmap != expected[t]) != 0) {
          ++mismatches[t];
        }
      }
    });
  }
  for (auto& thread : threads) thread.join();
  for (size_t t = 0; t < images.size(); ++t) EXPECT_EQ(mismatches[t], 0) << "thread " << t;
}

TEST_F(HeatmapOnnx, HeatmapForAScanFrameIsRunOnItsImage) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  EXPECT_EQ(provider->name(), "onnx");
  Scan scan;
  scan.dir = "/nonexistent/scan";
  scan.frames.push_back(FrameEntry{0, 0, "frame_000000.png"});
  const cv::Mat image = SyntheticComb({32, 24});
  const Result<cv::Mat> from_scan = provider->Heatmap(scan, 0, image);
  const Result<cv::Mat> direct = provider->Run(image);
  ASSERT_TRUE(from_scan.ok()) << from_scan.error().message;
  ASSERT_TRUE(direct.ok()) << direct.error().message;
  EXPECT_EQ(cv::countNonZero(*from_scan != *direct), 0);
  // An error names the frame.
  const Result<cv::Mat> bad = provider->Heatmap(scan, 0, cv::Mat());
  ASSERT_FALSE(bad.ok());
  EXPECT_NE(bad.error().message.find("frame_000000.png"), std::string::npos) << bad.error().message;
}

TEST_F(HeatmapOnnx, WrongOutputShapeIsAnError) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kTwoChannel)));
  ASSERT_NE(provider, nullptr);
  Result<cv::Mat> heatmap = Error{"not run"};
  EXPECT_NO_THROW(heatmap = provider->Run(SyntheticComb({16, 12})));
  ASSERT_FALSE(heatmap.ok());
  EXPECT_NE(heatmap.error().message.find("unexpected network output 1x2x12x16"), std::string::npos)
      << heatmap.error().message;
}

TEST_F(HeatmapOnnx, BadInputImageIsAnError) {
  auto provider = MustCreate(OptionsFor(ModelPath(TinyModel::kSigmoid3x3)));
  ASSERT_NE(provider, nullptr);
  for (const cv::Mat& image : {cv::Mat(), cv::Mat(8, 8, CV_32FC1, cv::Scalar(0.5)),
                               cv::Mat(8, 8, CV_8UC3, cv::Scalar(1, 2, 3))}) {
    Result<cv::Mat> heatmap = Error{"not run"};
    EXPECT_NO_THROW(heatmap = provider->Run(image));
    EXPECT_FALSE(heatmap.ok());
  }
}

TEST_F(HeatmapOnnx, TruncatedModelIsAnError) {
  std::ifstream in(ModelPath(TinyModel::kSigmoid3x3), std::ios::binary);
  const std::string bytes((std::istreambuf_iterator<char>(in)), {});
  ASSERT_GT(bytes.size(), 100u);
  const fs::path truncated = testing::TempDir("heatmap_truncated") / "truncated.onnx";
  std::ofstream(truncated, std::ios::binary) << bytes.substr(0, bytes.size() / 2);
  Result<std::unique_ptr<OnnxHeatmapProvider>> provider = Error{"not run"};
  EXPECT_NO_THROW(provider = OnnxHeatmapProvider::Create(OptionsFor(truncated)));
  ASSERT_FALSE(provider.ok());
  EXPECT_NE(provider.error().message.find(truncated.string()), std::string::npos) << provider.error().message;
}

// The error paths below need no model: they run without python3-onnx.

Result<std::unique_ptr<OnnxHeatmapProvider>> CreateWithoutThrowing(const OnnxHeatmapOptions& options) {
  Result<std::unique_ptr<OnnxHeatmapProvider>> provider = Error{"not run"};
  EXPECT_NO_THROW(provider = OnnxHeatmapProvider::Create(options));
  return provider;
}

TEST(HeatmapOnnxErrors, MissingModelFileIsAnError) {
  const fs::path missing = testing::TempDir("heatmap_missing") / "no_such_model.onnx";
  const auto provider = CreateWithoutThrowing(OptionsFor(missing));
  ASSERT_FALSE(provider.ok());
  EXPECT_NE(provider.error().message.find(missing.string()), std::string::npos) << provider.error().message;
}

TEST(HeatmapOnnxErrors, CorruptModelFilesAreErrors) {
  const fs::path dir = testing::TempDir("heatmap_corrupt");
  std::vector<fs::path> files;
  files.push_back(dir / "empty.onnx");
  std::ofstream(files.back()).flush();
  files.push_back(dir / "text.onnx");
  std::ofstream(files.back()) << "this is not a protobuf, it is a bee\n";
  files.push_back(dir / "noise.onnx");
  {
    cv::Mat noise(1, 4096, CV_8UC1);
    cv::RNG(42).fill(noise, cv::RNG::UNIFORM, 0, 256);
    std::ofstream(files.back(), std::ios::binary).write(reinterpret_cast<const char*>(noise.data), noise.total());
  }
  files.push_back(dir);  // a directory, not a file
  for (const fs::path& file : files) {
    const auto provider = CreateWithoutThrowing(OptionsFor(file));
    ASSERT_FALSE(provider.ok()) << file;
    EXPECT_NE(provider.error().message.find(file.string()), std::string::npos) << provider.error().message;
    EXPECT_EQ(provider.error().message.find('\n'), std::string::npos) << provider.error().message;
  }
}

TEST(HeatmapOnnxErrors, InvalidOptionsAreRejected) {
  struct Case {
    OnnxHeatmapOptions options;
    const char* field;
  };
  std::vector<Case> cases;
  cases.push_back({OnnxHeatmapOptions{}, "model_path"});
  OnnxHeatmapOptions o = OptionsFor("model.onnx");
  o.input_width = 32;  // without input_height
  cases.push_back({o, "input_height"});
  o = OptionsFor("model.onnx");
  o.input_width = -1;
  o.input_height = -1;
  cases.push_back({o, "input_width"});
  o = OptionsFor("model.onnx");
  o.input_scale = 0;
  cases.push_back({o, "input_scale"});
  o = OptionsFor("model.onnx");
  o.input_mean = std::nan("");
  cases.push_back({o, "input_mean"});
  for (const Case& c : cases) {
    std::string error;
    EXPECT_FALSE(c.options.IsValid(&error)) << c.field;
    EXPECT_NE(error.find(c.field), std::string::npos) << error;
    const auto provider = CreateWithoutThrowing(c.options);
    ASSERT_FALSE(provider.ok()) << c.field;
    EXPECT_NE(provider.error().message.find(c.field), std::string::npos) << provider.error().message;
  }
  EXPECT_TRUE(OptionsFor("model.onnx").IsValid(nullptr));
}

// ScanHeatmapProvider: the scan's own heatmaps/ folder.

TEST(HeatmapScan, ScanWithoutHeatmapsIsAnError) {
  Scan scan;
  scan.dir = "/nonexistent/scan";
  scan.frames.push_back(FrameEntry{0, 0, "frame_000000.png"});
  scan.has_heatmaps = false;
  const ScanHeatmapProvider provider;
  EXPECT_EQ(provider.name(), "scan");
  const Result<cv::Mat> heatmap = provider.Heatmap(scan, 0, cv::Mat(4, 4, CV_8UC1));
  ASSERT_FALSE(heatmap.ok());
  EXPECT_NE(heatmap.error().message.find("heatmaps"), std::string::npos) << heatmap.error().message;
}

TEST(HeatmapScan, FrameOutOfRangeIsAnError) {
  Scan scan;
  scan.dir = "/nonexistent/scan";
  scan.has_heatmaps = true;
  const Result<cv::Mat> heatmap = ScanHeatmapProvider().Heatmap(scan, 3, cv::Mat(4, 4, CV_8UC1));
  EXPECT_FALSE(heatmap.ok());
}

TEST(HeatmapScan, ReadsTheScansHeatmapsAndChecksTheirSize) {
  ScanMeta meta;
  meta.scan_id = "heatmap-test";
  meta.robot = "test";
  meta.side = "a";
  meta.width = 24;
  meta.height = 16;
  const fs::path dir = testing::TempDir("heatmap_scan") / "scan";
  auto writer = ScanWriter::Create(dir, meta);
  ASSERT_TRUE(writer.ok()) << writer.error().message;
  std::vector<cv::Mat> heatmaps;
  ASSERT_TRUE(writer->AddPosition({0, 0.0, 0.0}).ok());
  for (int i = 0; i < 2; ++i) {
    const cv::Mat image = SyntheticComb({meta.width, meta.height});
    cv::Mat heatmap(meta.height, meta.width, CV_8UC1, cv::Scalar(0));
    cv::circle(heatmap, {6 + 10 * i, 8}, 4, cv::Scalar(200 + i), cv::FILLED);
    heatmaps.push_back(heatmap);
    const Status added = writer->AddFrame(i, 1000 * (i + 1), image, heatmap);
    ASSERT_TRUE(added.ok()) << added.error().message;
  }
  ASSERT_TRUE(writer->AddPosition({3000, 1.0, 0.0}).ok());
  const auto finished = writer->Finish();
  ASSERT_TRUE(finished.ok()) << finished.error().message;

  const Result<Scan> scan = LoadScan(*finished);
  ASSERT_TRUE(scan.ok()) << scan.error().message;
  ASSERT_TRUE(scan->has_heatmaps);
  ASSERT_EQ(scan->frames.size(), 2u);
  const ScanHeatmapProvider provider;
  for (size_t k = 0; k < 2; ++k) {
    const Result<cv::Mat> heatmap = provider.Heatmap(*scan, k, cv::Mat(meta.height, meta.width, CV_8UC1));
    ASSERT_TRUE(heatmap.ok()) << heatmap.error().message;
    ASSERT_EQ(heatmap->type(), CV_8UC1);
    EXPECT_EQ(cv::countNonZero(*heatmap != heatmaps[k]), 0) << "frame " << k;
  }
  const Result<cv::Mat> mismatched = provider.Heatmap(*scan, 0, cv::Mat(meta.height + 1, meta.width, CV_8UC1));
  ASSERT_FALSE(mismatched.ok());
  EXPECT_NE(mismatched.error().message.find("frame_000000.png"), std::string::npos) << mismatched.error().message;
}

}  // namespace
}  // namespace combwatch
