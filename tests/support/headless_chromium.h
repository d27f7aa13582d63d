// Debian's headless Chromium for the page tests (the mosaic viewer, the scan
// report): run with a DOM dump or a screenshot, its console read back.
#pragma once

#include <filesystem>
#include <optional>
#include <string>
#include <vector>

namespace combwatch::testing {

// /usr/bin/chromium (or chromium-browser); nullopt when not installed.
std::optional<std::filesystem::path> Chromium();

struct HeadlessChromium {
  std::filesystem::path chromium, profile, log;
  // Runs `chromium --headless ... WHAT URL >stdout_file 2>>log`; the exit
  // status. As root it needs --no-sandbox; no GPU, no first-run noise.
  // Console messages go to the log (--enable-logging=stderr --v=0) as
  // "...:INFO:CONSOLE(line)] "message", source: url". The virtual time
  // budget lets the page finish loading before the DOM or the picture is taken.
  int Run(const std::string& what, const std::string& url, const std::filesystem::path& stdout_file) const;
};

// The log's console lines and uncaught errors.
std::vector<std::string> ConsoleLines(const std::filesystem::path& log);

// The value of attribute `name` of the element with id="`id`" in a dumped DOM.
std::optional<std::string> ElementAttribute(const std::string& dom, const std::string& id, const std::string& name);

}  // namespace combwatch::testing
