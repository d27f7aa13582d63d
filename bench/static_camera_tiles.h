// Tile pairs cut from the static-camera BeesBook frames (../shared/data/beesbook):
// the comb stands still, the bees really moved between the two moments, so the
// true relative transform of two windows is the difference of their offsets.
#pragma once

#include <cstdint>
#include <filesystem>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "core/affine.h"
#include "core/result.h"

namespace combwatch::bench {

struct TilePair {
  cv::Mat tile_i, tile_j;  // CV_8UC1, views into the loaded frames
  Affine2 truth;           // T_ij
  Affine2 init;            // truth with an odometry-like error
  int frame_i = 0, frame_j = 0;
};

struct TilePairOptions {
  int width = 960, height = 540;
  double step_min = 0.2, step_max = 0.35;  // intra-row step as a share of the width
  double max_dy_px = 15;                   // cross-track wobble
  double init_error_px = 10;               // odometry error, uniform in a disc of this radius
  // The comb region of the frames (README of the data): windows stay inside.
  cv::Rect comb{440, 60, 3160, 2930};
  uint64_t seed = 7;
};

// Loads the frames whose names start with `prefix` ("c0_2016_" or "c0_2015_").
Result<std::vector<cv::Mat>> LoadBeesbookFrames(const std::filesystem::path& dir, const std::string& prefix);

// `count` pairs, each from two different frames.
std::vector<TilePair> MakeTilePairs(const std::vector<cv::Mat>& frames, int count, const TilePairOptions& options);


}  // namespace combwatch::bench

namespace combwatch::bench {

// A serpentine scan cut from the static frames: tile k of the scan is a window
// of frame (k mod F), so consecutive tiles come from different moments (the
// bees moved, the comb did not). Written in the scan format with truth.csv and
// positions carrying an odometry-like error, so it goes through exactly the
// code path of a recorded scan.
struct BeesbookScanOptions {
  int width = 960, height = 540;
  double step_x = 0.27;       // share of the width per step within a row
  double step_y = 0.8;        // share of the height per row
  double noise_px = 3.0;      // per-frame odometry noise (sigma, px)
  double drift_px = 0.4;      // per-step drift (px), opposite in reverse rows: a backlash-like lag
  int phase_x = 0, phase_y = 0;  // start offset inside the comb region
  cv::Rect comb{440, 60, 3160, 2930};
  uint64_t seed = 3;
  std::string scan_id = "beesbook";
};

Status WriteBeesbookScan(const std::vector<cv::Mat>& frames, const std::filesystem::path& out,
                         const BeesbookScanOptions& options);

}  // namespace combwatch::bench
