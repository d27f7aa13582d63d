#include "tests/support/headless_chromium.h"

#include <sys/wait.h>

#include <cstdlib>
#include <fstream>
#include <regex>
#include <sstream>

namespace combwatch::testing {
namespace fs = std::filesystem;

std::optional<fs::path> Chromium() {
  for (const char* p : {"/usr/bin/chromium", "/usr/bin/chromium-browser"})
    if (fs::exists(p)) return fs::path(p);
  return std::nullopt;
}

int HeadlessChromium::Run(const std::string& what, const std::string& url, const fs::path& stdout_file) const {
  const std::string cmd = "timeout 120 " + chromium.string() +
                          " --headless --no-sandbox --disable-gpu --no-first-run --no-default-browser-check"
                          " --disable-extensions --disable-background-networking --disable-component-update"
                          " --disable-sync --mute-audio --user-data-dir=" + profile.string() +
                          " --enable-logging=stderr --v=0 --virtual-time-budget=8000 " + what + " '" + url + "' >" +
                          stdout_file.string() + " 2>>" + log.string();
  const int rc = std::system(cmd.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::vector<std::string> ConsoleLines(const fs::path& log) {
  std::ifstream in(log);
  std::vector<std::string> out;
  std::string line;
  while (std::getline(in, line))
    if (line.find(":CONSOLE") != std::string::npos || line.find("Uncaught") != std::string::npos) out.push_back(line);
  return out;
}

std::optional<std::string> ElementAttribute(const std::string& dom, const std::string& id, const std::string& name) {
  const size_t at = dom.find("id=\"" + id + "\"");
  if (at == std::string::npos) return std::nullopt;
  const size_t open = dom.rfind('<', at), close = dom.find('>', at);
  const std::string tag = dom.substr(open, close - open);
  std::smatch m;
  if (!std::regex_search(tag, m, std::regex(" " + name + "=\"([^\"]*)\""))) return std::nullopt;
  return m[1].str();
}

}  // namespace combwatch::testing
