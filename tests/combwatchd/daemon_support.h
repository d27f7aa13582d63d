// Helpers shared by the combwatchd end-to-end tests (storage, soak): sim
// scans, metric sums from an exposition, a scrape, the history's rows.
#pragma once

#include <sys/types.h>

#include <cstdint>
#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace combwatch::testing {

// The path of a built binary ("combwatch", "combwatchd") as a string.
std::string Bin(const std::string& name);

// `combwatch sim --preset small` into `dir` with the given scan id and seed;
// fails the calling test (and returns false) when the simulator does.
bool SmallScan(const std::filesystem::path& dir, const std::string& scan_id, uint64_t seed);

// Sum of a metric's samples (every label set, or those whose line contains
// `label_filter`) in a Prometheus exposition text; nullopt when absent.
std::optional<double> MetricSum(const std::string& exposition, const std::string& name,
                                const std::string& label_filter = "");

// GET /metrics on 127.0.0.1:port; nullopt unless it answered 200.
std::optional<std::string> Scrape(int port, int timeout_ms = 1000);

// frames.csv rows of a scan directory (header left out).
std::vector<std::string> FrameRows(const std::filesystem::path& scan);

}  // namespace combwatch::testing
