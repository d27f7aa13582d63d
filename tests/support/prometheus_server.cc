#include "tests/support/prometheus_server.h"

#include <fcntl.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/prctl.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <sstream>
#include <thread>

#include <nlohmann/json.hpp>

#include "tests/support/http_client.h"

namespace combwatch::testing {
namespace fs = std::filesystem;

namespace {

std::optional<fs::path> FindOnPath(const std::string& binary) {
  if (binary.find('/') != std::string::npos) {
    if (access(binary.c_str(), X_OK) == 0) return fs::path(binary);
    return std::nullopt;
  }
  const char* path = std::getenv("PATH");
  std::stringstream dirs(path ? path : "/usr/bin:/bin");
  std::string dir;
  while (std::getline(dirs, dir, ':')) {
    const fs::path candidate = fs::path(dir.empty() ? "." : dir) / binary;
    if (access(candidate.c_str(), X_OK) == 0) return candidate;
  }
  return std::nullopt;
}

// A loopback port nobody listens on right now (the server may still lose a
// race for it; Start retries).
Result<int> FreeLoopbackPort() {
  const int fd = socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return Error{std::string("socket: ") + std::strerror(errno)};
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  if (bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
      getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
    close(fd);
    return Error{std::string("bind 127.0.0.1:0: ") + std::strerror(errno)};
  }
  close(fd);
  return int(ntohs(a.sin_port));
}

std::string Tail(const fs::path& file, size_t bytes = 1500) {
  std::ifstream in(file);
  std::string all((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  return all.size() > bytes ? all.substr(all.size() - bytes) : all;
}

}  // namespace

bool PrometheusServer::Available(const std::string& binary) { return FindOnPath(binary).has_value(); }

PrometheusServer::PrometheusServer(pid_t pid, int port, fs::path work_dir)
    : pid_(pid), port_(port), work_dir_(std::move(work_dir)) {}

PrometheusServer::~PrometheusServer() { Stop(); }

Result<std::unique_ptr<PrometheusServer>> PrometheusServer::Start(const PrometheusServerOptions& o) {
  const auto binary = FindOnPath(o.binary);
  if (!binary) return Error{o.binary + ": not found on PATH"};
  std::error_code ec;
  if (!fs::is_directory(o.work_dir, ec)) return Error{o.work_dir.string() + ": not a directory"};
  if (o.targets.empty()) return Error{"prometheus: no scrape targets"};

  const fs::path config = o.work_dir / "prometheus.yml";
  {
    std::ofstream out(config);
    char interval[32];
    std::snprintf(interval, sizeof interval, "%gs", o.scrape_interval_seconds);
    out << "global:\n  scrape_interval: " << interval << "\n  evaluation_interval: " << interval << "\n"
        << "scrape_configs:\n  - job_name: combwatch\n    scrape_interval: " << interval
        << "\n    scrape_timeout: " << interval << "\n    metrics_path: /metrics\n    static_configs:\n"
        << "      - targets: [";
    for (size_t i = 0; i < o.targets.size(); ++i) out << (i ? ", " : "") << "'" << o.targets[i] << "'";
    out << "]\n";
    if (!o.rule_files.empty()) {
      out << "rule_files:\n";
      for (const fs::path& f : o.rule_files) out << "  - '" << fs::absolute(f).string() << "'\n";
    }
    if (!out) return Error{config.string() + ": cannot write"};
  }
  const fs::path log = o.work_dir / "prometheus.log";

  std::string last_error;
  for (int attempt = 0; attempt < 3; ++attempt) {
    auto port = FreeLoopbackPort();
    if (!port.ok()) return port.error();
    const std::string listen = "--web.listen-address=127.0.0.1:" + std::to_string(*port);
    const std::string cfg = "--config.file=" + config.string();
    const std::string tsdb = "--storage.tsdb.path=" + (o.work_dir / ("tsdb" + std::to_string(attempt))).string();
    const pid_t parent = getpid();
    const pid_t pid = fork();
    if (pid < 0) return Error{std::string("fork: ") + std::strerror(errno)};
    if (pid == 0) {
      // The server must not outlive a test that crashes.
      prctl(PR_SET_PDEATHSIG, SIGTERM);
      if (getppid() != parent) _exit(127);
      const int fd = open(log.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
      if (fd >= 0) {
        dup2(fd, 1);
        dup2(fd, 2);
      }
      execl(binary->c_str(), binary->c_str(), cfg.c_str(), tsdb.c_str(), listen.c_str(),
            "--storage.tsdb.retention.time=1h", "--log.level=warn",
            static_cast<char*>(nullptr));
      _exit(127);
    }
    std::unique_ptr<PrometheusServer> server(new PrometheusServer(pid, *port, o.work_dir));
    const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(o.startup_timeout_ms);
    bool exited = false;
    while (std::chrono::steady_clock::now() < deadline) {
      int status = 0;
      if (waitpid(pid, &status, WNOHANG) == pid) {
        server->pid_ = -1;
        exited = true;
        break;
      }
      auto r = HttpRequest("127.0.0.1", *port, "GET", "/-/ready", "", 2000);
      if (r.ok() && r->status == 200) return server;
      std::this_thread::sleep_for(std::chrono::milliseconds(100));
    }
    last_error = "prometheus " + std::string(exited ? "exited" : "not ready in time") + " on port " +
                 std::to_string(*port) + ": " + Tail(log);
    if (!exited) return Error{last_error};  // the destructor stops it
  }
  return Error{last_error};
}

Result<std::vector<PromSample>> PrometheusServer::Query(const std::string& promql) {
  auto r = HttpRequest("127.0.0.1", port_, "GET", "/api/v1/query?query=" + UrlEncode(promql), "", 5000);
  if (!r.ok()) return r.error();
  const nlohmann::json j = nlohmann::json::parse(r->body, nullptr, false);
  if (j.is_discarded()) return Error{"query " + promql + ": HTTP " + std::to_string(r->status) + ", body not JSON"};
  if (j.value("status", "") != "success") {
    return Error{"query " + promql + ": " + j.value("errorType", "") + ": " + j.value("error", r->body)};
  }
  std::vector<PromSample> out;
  const auto& data = j["data"];
  const std::string type = data.value("resultType", "");
  auto value_of = [](const nlohmann::json& pair) { return std::strtod(pair[1].get<std::string>().c_str(), nullptr); };
  if (type == "scalar") {
    out.push_back({{}, value_of(data["result"])});
  } else if (type == "vector") {
    for (const auto& s : data["result"]) {
      PromSample p;
      for (const auto& [k, v] : s["metric"].items()) p.labels[k] = v.get<std::string>();
      p.value = value_of(s["value"]);
      out.push_back(std::move(p));
    }
  } else {
    return Error{"query " + promql + ": unsupported result type " + type};
  }
  return out;
}

Result<std::vector<PromSample>> PrometheusServer::WaitForQuery(const std::string& promql, int timeout_ms) {
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::milliseconds(timeout_ms);
  for (;;) {
    auto r = Query(promql);
    if (!r.ok()) return r.error();
    if (!r->empty()) return r;
    if (std::chrono::steady_clock::now() > deadline) {
      return Error{"query " + promql + ": no samples within " + std::to_string(timeout_ms) + " ms"};
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(200));
  }
}

Result<std::vector<PromAlert>> PrometheusServer::Alerts() {
  auto r = HttpRequest("127.0.0.1", port_, "GET", "/api/v1/alerts", "", 5000);
  if (!r.ok()) return r.error();
  const nlohmann::json j = nlohmann::json::parse(r->body, nullptr, false);
  if (j.is_discarded() || j.value("status", "") != "success") {
    return Error{"alerts: HTTP " + std::to_string(r->status) + ": " + r->body.substr(0, 300)};
  }
  std::vector<PromAlert> out;
  for (const auto& a : j["data"]["alerts"]) {
    PromAlert p;
    for (const auto& [k, v] : a["labels"].items()) p.labels[k] = v.get<std::string>();
    for (const auto& [k, v] : a["annotations"].items()) p.annotations[k] = v.get<std::string>();
    p.state = a.value("state", "");
    p.value = std::strtod(a.value("value", "nan").c_str(), nullptr);
    out.push_back(std::move(p));
  }
  return out;
}

void PrometheusServer::Stop() {
  if (pid_ <= 0) return;
  kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::seconds(10);
  int status = 0;
  while (waitpid(pid_, &status, WNOHANG) == 0) {
    if (std::chrono::steady_clock::now() > deadline) {
      kill(pid_, SIGKILL);
      waitpid(pid_, &status, 0);
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  pid_ = -1;
}

}  // namespace combwatch::testing
