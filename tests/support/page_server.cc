#include "tests/support/page_server.h"

namespace combwatch::testing {

Result<std::unique_ptr<PageServer>> PageServer::Start(const std::filesystem::path& root) {
  std::unique_ptr<PageServer> page(new PageServer());
  PageServer* self = page.get();
  auto server = http::StaticFileServer::Start(root, http::StaticServerOptions{"127.0.0.1:0"},
                                              [self](const http::AccessLogEntry& e) {
                                                std::lock_guard<std::mutex> lock(self->mutex_);
                                                self->requests_.push_back(e);
                                              });
  if (!server.ok()) return server.error();
  page->server_ = std::move(server).value();
  return page;
}

std::string PageServer::url() const { return server_->url(); }

void PageServer::Stop() { server_->Stop(); }

std::vector<http::AccessLogEntry> PageServer::Requests() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return requests_;
}

std::set<std::string> PageServer::TargetsWithStatus() const {
  std::set<std::string> out;
  for (const auto& e : Requests())
    if (e.target != "/favicon.ico") out.insert(e.target + " " + std::to_string(e.status));
  return out;
}

}  // namespace combwatch::testing
