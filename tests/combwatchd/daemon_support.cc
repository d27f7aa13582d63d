#include "tests/combwatchd/daemon_support.h"

#include <gtest/gtest.h>

#include <chrono>
#include <fstream>
#include <sstream>

#include "tests/support/http_client.h"
#include "tests/support/process.h"
#include "tests/tests_common.h"

namespace fs = std::filesystem;

namespace combwatch::testing {

std::string Bin(const std::string& name) { return BinaryPath(name).string(); }

bool SmallScan(const fs::path& dir, const std::string& scan_id, uint64_t seed) {
  const pid_t pid = Spawn({Bin("combwatch"), "sim", "--preset", "small", "--seed", std::to_string(seed), "--scan-id",
                           scan_id, "--out", dir.string(), "-q", "--threads", "2"});
  const auto rc = WaitExit(pid, std::chrono::seconds(120));
  EXPECT_EQ(rc, std::optional<int>(0)) << "combwatch sim for " << scan_id;
  return rc == std::optional<int>(0);
}

std::optional<double> MetricSum(const std::string& exposition, const std::string& name,
                                const std::string& label_filter) {
  std::optional<double> sum;
  std::istringstream in(exposition);
  std::string line;
  while (std::getline(in, line)) {
    if (line.empty() || line[0] == '#') continue;
    if (line.compare(0, name.size(), name) != 0) continue;
    const char next = line.size() > name.size() ? line[name.size()] : ' ';
    if (next != '{' && next != ' ') continue;
    if (!label_filter.empty() && line.find(label_filter) == std::string::npos) continue;
    sum = sum.value_or(0) + std::stod(line.substr(line.rfind(' ') + 1));
  }
  return sum;
}

std::optional<std::string> Scrape(int port, int timeout_ms) {
  auto m = HttpRequest("127.0.0.1", port, "GET", "/metrics", "", timeout_ms);
  if (!m.ok() || m->status != 200) return std::nullopt;
  return m->body;
}

std::vector<std::string> FrameRows(const fs::path& scan) {
  std::ifstream in(scan / "frames.csv");
  std::vector<std::string> rows;
  std::string line;
  std::getline(in, line);  // header
  while (std::getline(in, line))
    if (!line.empty()) rows.push_back(line);
  return rows;
}

}  // namespace combwatch::testing
