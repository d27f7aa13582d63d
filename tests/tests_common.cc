#include "tests/tests_common.h"

#include <cstdlib>
#include <system_error>
#include <unistd.h>
#include <vector>

namespace combwatch::testing {
namespace fs = std::filesystem;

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

fs::path BinaryPath(const std::string& name) { return fs::path(COMBWATCH_BINARY_DIR) / name; }

}  // namespace combwatch::testing
