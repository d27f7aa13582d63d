// A real Prometheus server for end-to-end tests (Debian's `prometheus`).
//
// Start() writes a prometheus.yml that scrapes the given loopback targets
// ("127.0.0.1:PORT", path /metrics) every scrape_interval_seconds, starts
// `prometheus` with its TSDB in work_dir and --web.listen-address on a free
// loopback port, and waits until /-/ready answers 200. With rule_files, the
// server evaluates them at the scrape interval and Alerts() reads
// /api/v1/alerts. Query() runs an
// instant query through /api/v1/query and returns the vector's samples.
// The destructor (or Stop()) sends SIGTERM to the server's pid and waits for
// it (SIGKILL after a grace period); nothing else is ever signalled.
// Available() is false when no prometheus binary is on PATH: tests skip.
// Errors carry the server's stderr tail (work_dir/prometheus.log).
#pragma once

#include <sys/types.h>

#include <filesystem>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "core/result.h"

namespace combwatch::testing {

struct PrometheusServerOptions {
  std::vector<std::string> targets;       // "127.0.0.1:PORT"
  std::filesystem::path work_dir;         // config, TSDB, log; must exist
  std::string binary = "prometheus";      // looked up on PATH
  double scrape_interval_seconds = 1;      // also the rule evaluation interval
  std::vector<std::filesystem::path> rule_files;  // alerting / recording rules to load
  int startup_timeout_ms = 30000;
};

struct PromSample {
  std::map<std::string, std::string> labels;  // including __name__
  double value = 0;
};

// One entry of /api/v1/alerts.
struct PromAlert {
  std::map<std::string, std::string> labels;  // including alertname and severity
  std::map<std::string, std::string> annotations;
  std::string state;                          // "pending" or "firing"
  double value = 0;
};

class PrometheusServer {
 public:
  static bool Available(const std::string& binary = "prometheus");
  static Result<std::unique_ptr<PrometheusServer>> Start(const PrometheusServerOptions& options);
  ~PrometheusServer();
  PrometheusServer(const PrometheusServer&) = delete;
  PrometheusServer& operator=(const PrometheusServer&) = delete;

  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  // Instant query (PromQL) at the server's now.
  Result<std::vector<PromSample>> Query(const std::string& promql);
  // Polls Query until it returns at least one sample (a scrape has landed) or
  // timeout_ms passes.
  Result<std::vector<PromSample>> WaitForQuery(const std::string& promql, int timeout_ms);
  // Every pending or firing alert (GET /api/v1/alerts).
  Result<std::vector<PromAlert>> Alerts();
  void Stop();

 private:
  PrometheusServer(pid_t pid, int port, std::filesystem::path work_dir);
  pid_t pid_ = -1;
  int port_ = 0;
  std::filesystem::path work_dir_;
};

}  // namespace combwatch::testing
