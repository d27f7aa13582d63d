#include "tests/tests_common.h"

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <stdexcept>
#include <system_error>
#include <unistd.h>
#include <vector>

#include <nlohmann/json.hpp>

namespace combwatch::testing {
namespace fs = std::filesystem;

int RunCombwatch(const std::string& args) {
  const std::string cmd = BinaryPath("combwatch").string() + " " + args + " >/dev/null 2>&1";
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

size_t SmallPresetMapCandidates() {
  const fs::path report = fs::path(COMBWATCH_SOURCE_DIR) / "tests/regression/expected/sim-can/map/report.json";
  std::ifstream in(report);
  if (!in) throw std::runtime_error(report.string() + ": cannot read");
  const nlohmann::json j = nlohmann::json::parse(in);
  return j.at("edges").at("intra").at("candidates").get<size_t>() +
         j.at("edges").at("inter").at("candidates").get<size_t>();
}

std::optional<fs::path> BeesbookDir() {
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("COMBWATCH_SHARED")) candidates.push_back(fs::path(env) / "data/beesbook");
  candidates.push_back(fs::path(COMBWATCH_SOURCE_DIR) / "../shared/data/beesbook");
  for (const auto& c : candidates) {
    std::error_code ec;
    if (fs::exists(c / "c0_2016_01.png", ec)) return fs::weakly_canonical(c);
  }
  return std::nullopt;
}

namespace {
struct TempDirs {
  std::vector<fs::path> dirs;
  ~TempDirs() {
    if (std::getenv("COMBWATCH_KEEP_TEST_DIRS")) return;
    for (const auto& d : dirs) {
      std::error_code ec;
      fs::remove_all(d, ec);
    }
  }
};
TempDirs& Registry() {
  static TempDirs r;
  return r;
}
}  // namespace

fs::path TempDir(const std::string& name) {
  fs::path d = fs::path(COMBWATCH_BINARY_DIR) / "test-tmp" / (name + "-" + std::to_string(::getpid()));
  std::error_code ec;
  fs::remove_all(d, ec);
  fs::create_directories(d);
  Registry().dirs.push_back(d);
  return d;
}

std::string RawHttp(int port, const std::string& request) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return "";
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(static_cast<uint16_t>(port));
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  timeval tv{10, 0};
  ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
  std::string response;
  if (::connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) == 0 &&
      ::send(fd, request.data(), request.size(), MSG_NOSIGNAL) == static_cast<ssize_t>(request.size())) {
    char buffer[65536];
    ssize_t n;
    while ((n = ::recv(fd, buffer, sizeof buffer, 0)) > 0) response.append(buffer, static_cast<size_t>(n));
  }
  ::close(fd);
  return response;
}

fs::path BinaryPath(const std::string& name) { return fs::path(COMBWATCH_BINARY_DIR) / name; }

}  // namespace combwatch::testing
