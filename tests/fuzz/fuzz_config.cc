// Fuzzes the daemon's TOML config loader (ParseDaemonConfig, toml++ plus the
// strict key, type and range checks). A configuration it accepts must be
// valid by DaemonConfig's own rule; one it refuses must say why, with every
// problem listed.
#include <cstdio>
#include <cstdlib>
#include <string>
#include <string_view>
#include <vector>

#include "daemon/config/config.h"

namespace {

void Check(bool ok, const char* what) {
  if (!ok) {
    std::fprintf(stderr, "fuzz_config: invariant violated: %s\n", what);
    std::abort();
  }
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  std::vector<std::string> problems;
  const auto config = combwatch::daemon::ParseDaemonConfig(text, "fuzz.toml", &problems);
  if (config) {
    std::string error;
    Check(config->IsValid(&error), "an accepted configuration is valid");
    Check(config->Problems().empty(), "an accepted configuration has no problems");
    Check(problems.empty(), "an accepted configuration reports no problems");
  } else {
    Check(!config.error().message.empty(), "a refusal says why");
    Check(!problems.empty(), "a refusal lists its problems");
  }
  return 0;
}
