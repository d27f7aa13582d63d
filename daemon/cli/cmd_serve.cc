// combwatch serve: a map folder over HTTP, so its index.html can be opened in
// a browser (daemon/http/static_server.h: GET/HEAD only, loopback by default,
// nothing outside the folder). Runs until SIGINT or SIGTERM.
#include <csignal>
#include <cstdio>

#include "daemon/cli/cli_common.h"
#include "daemon/http/static_server.h"

namespace combwatch::cli {
namespace {

struct ServeArgs {
  std::string dir;
  std::string bind = "127.0.0.1:8000";
  bool allow_remote = false;
  bool quiet = false;
};

void Bind(CLI::App& c, ServeArgs& a) {
  c.add_option("dir", a.dir, "Folder to serve (a map or mosaic output)")->required();
  c.add_option("--bind", a.bind, "HOST:PORT or [IPv6]:PORT; port 0 picks a free one")->capture_default_str();
  c.add_flag("--allow-remote", a.allow_remote, "Allow a non-loopback --bind (exposes the folder to the network)");
  c.add_flag("-q,--quiet", a.quiet, "No access log");
}

int Run(const ServeArgs& a) {
  // Blocked before the server's threads exist, so they inherit the mask and
  // only sigwait below sees the signals.
  sigset_t stop;
  sigemptyset(&stop);
  sigaddset(&stop, SIGINT);
  sigaddset(&stop, SIGTERM);
  pthread_sigmask(SIG_BLOCK, &stop, nullptr);

  http::StaticServerOptions o;
  o.bind = a.bind;
  o.allow_remote = a.allow_remote;
  http::AccessLog log;
  if (!a.quiet) {
    log = [](const http::AccessLogEntry& e) {
      std::printf("%s %s %s %d %llu\n", e.peer.c_str(), e.method.c_str(), e.target.c_str(), e.status,
                  static_cast<unsigned long long>(e.body_bytes));
      std::fflush(stdout);
    };
  }
  auto server = http::StaticFileServer::Start(a.dir, o, log);
  if (!server.ok()) return Fail(server.error().message);
  std::printf("serving %s at %s (Ctrl-C stops)\n", a.dir.c_str(), (*server)->url().c_str());
  std::fflush(stdout);
  int signal = 0;
  sigwait(&stop, &signal);
  (*server)->Stop();
  return 0;
}

}  // namespace

void AddServeCommand(CLI::App& app, Subcommands& out) {
  Register<ServeArgs>(app, out, "serve", "Serve a map folder over HTTP (GET/HEAD, loopback by default)", Bind, Run);
}

}  // namespace combwatch::cli
