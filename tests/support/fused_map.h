// The rolling fused map a combwatchd run left behind (mapping.fuse_last = 2,
// either backend), checked the same way by the local and the Slurm tests.
#pragma once

#include <filesystem>
#include <optional>
#include <string>

namespace combwatch::testing {

// STATE/maps holds one complete fused-ROBOT-SIDE folder of two maps: the
// newest scan's (`newest`) first, the other registered to it `offset_x_px`
// (within 3 px) along x, with its Deep Zoom layer. Failed checks are gtest
// failures that print `log`; returns the folder, nullopt when there is none.
std::optional<std::filesystem::path> ExpectFusedMapOfTwo(const std::filesystem::path& state, const std::string& newest,
                                                         double offset_x_px, const std::string& log);

}  // namespace combwatch::testing
