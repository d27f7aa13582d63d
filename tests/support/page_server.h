// The static file server of the page tests (the mosaic viewer, the scan
// report): a page's folder served on an ephemeral loopback port, every
// request it answered kept for the test to check.
#pragma once

#include <filesystem>
#include <memory>
#include <mutex>
#include <set>
#include <string>
#include <vector>

#include "core/result.h"
#include "daemon/http/static_server.h"

namespace combwatch::testing {

class PageServer {
 public:
  static Result<std::unique_ptr<PageServer>> Start(const std::filesystem::path& root);

  std::string url() const;  // "http://127.0.0.1:PORT/"
  void Stop();              // waits for the requests being served
  std::vector<http::AccessLogEntry> Requests() const;
  // Every target asked for with its status ("/index.html 200"), but the
  // browser's own /favicon.ico probe, which no page makes.
  std::set<std::string> TargetsWithStatus() const;

 private:
  PageServer() = default;
  mutable std::mutex mutex_;
  std::vector<http::AccessLogEntry> requests_;
  std::unique_ptr<http::StaticFileServer> server_;
};

}  // namespace combwatch::testing
