#include "daemon/cli/cli_common.h"

#include <unistd.h>

#include <algorithm>
#include <cstdlib>
#include <cstdio>
#include <fstream>
#include <thread>

#include "core/io/atomic_file.h"

namespace fs = std::filesystem;

namespace combwatch::cli {

int Fail(const std::string& message) {
  std::fprintf(stderr, "combwatch: %s\n", message.c_str());
  return kExitFailed;
}

void PrintIssues(const std::vector<ScanIssue>& issues) {
  for (const auto& issue : issues) std::fprintf(stderr, "combwatch: %s\n", issue.ToString().c_str());
}

int HardwareThreads() { return int(std::max(1u, std::thread::hardware_concurrency())); }

Result<fs::path> FindViewerDir() { return FindWebLibrary("openseadragon", "openseadragon.min.js"); }

Status WriteText(const fs::path& path, const std::string& text) { return WriteFileAtomically(path, text); }

ProgressBar::ProgressBar(std::string label, bool quiet) : label_(std::move(label)), enabled_(!quiet && isatty(2)) {}

ProgressBar::~ProgressBar() {
  if (enabled_ && drawn_) std::fprintf(stderr, "\n");
}

void ProgressBar::operator()(size_t done, size_t total) {
  if (!enabled_ || total == 0) return;
  const int percent = int(100 * done / total);
  if (percent == last_ && done != total) return;
  last_ = percent;
  drawn_ = true;
  const int width = 30, filled = int(width * done / total);
  std::fprintf(stderr, "\r%-10s [%.*s%*s] %3d%% %zu/%zu", label_.c_str(), filled, "##############################",
               width - filled, "", percent, done, total);
  std::fflush(stderr);
}

}  // namespace combwatch::cli
