#include "daemon/process/web_library.h"

#include <cstdlib>
#include <system_error>
#include <vector>

namespace combwatch {
namespace fs = std::filesystem;

Result<fs::path> FindWebLibrary(const std::string& name, const std::string& required_file) {
  std::vector<fs::path> candidates;
  if (const char* env = std::getenv("COMBWATCH_WEB_DIR")) candidates.push_back(fs::path(env) / name);
  std::error_code ec;
  const fs::path exe = fs::read_symlink("/proc/self/exe", ec);
  if (!ec) {
    candidates.push_back(exe.parent_path() / "web" / name);
    candidates.push_back(exe.parent_path().parent_path() / "share" / "combwatch" / "web" / name);
  }
  std::string looked;
  for (const auto& c : candidates) {
    if (fs::is_regular_file(c / required_file, ec)) return c;
    looked += (looked.empty() ? "" : ", ") + c.string();
  }
  return Error{"the " + name + " web library is not installed (looked in " + looked +
               "); build the combwatch_web target or set COMBWATCH_WEB_DIR"};
}

}  // namespace combwatch
