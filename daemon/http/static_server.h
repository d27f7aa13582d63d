// A minimal static file server: enough to view a map folder in a browser
// (`combwatch serve DIR`), small enough to read in one sitting.
//
// Contract: GET and HEAD only (anything else is 405); one request per
// connection (`Connection: close`); a target is a path under `root` and
// nothing else: percent-decoded once, query and fragment ignored, "." and
// ".." segments, NUL and control bytes, and hidden names (a segment starting
// with '.', e.g. a mosaic's staging folder) are refused, and the file's
// canonical path (symlinks resolved) must lie inside root's, so no target
// escapes it. A directory answers with its index.html (and a redirect to the
// slashed form, so relative links work). Content types come from the file
// extension (Deep Zoom .dzi is XML). Binds the loopback address by default; a
// non-loopback address needs allow_remote. Requests are limited in header
// size, time and parallel connections, so a stuck client cannot hold the
// server. No TLS, no ranges, no compression, no directory listings.
//
// Threads: one accept thread and one short-lived thread per connection, all
// owned by the server and joined (bounded by io_timeout_ms) by Stop() or the
// destructor. The access log callback runs on connection threads, one call
// at a time.
#pragma once

#include <cstdint>
#include <filesystem>
#include <functional>
#include <memory>
#include <optional>
#include <string>
#include <string_view>

#include "core/result.h"

namespace combwatch::http {

struct StaticServerOptions {
  std::string bind = "127.0.0.1:8000";  // HOST:PORT, [IPv6]:PORT; port 0 picks a free one
  bool allow_remote = false;            // needed to bind an address other than loopback
  int max_connections = 32;             // served at once; more get 503
  int io_timeout_ms = 10000;            // per read or write of a connection
  bool IsValid(std::string* error) const;
};

// The request line of an HTTP/1.x request head ("GET /a HTTP/1.1\r\n...").
struct RequestLine {
  std::string method;
  std::string target;
  std::string version;  // "HTTP/1.0" or "HTTP/1.1"
};
// An error names what is wrong with the head (answered with 400).
Result<RequestLine> ParseRequestLine(std::string_view head);

// %XX escapes decoded (and '+' as a space when `plus_is_space`, as in a
// query); nullopt on a malformed escape.
std::optional<std::string> PercentDecode(std::string_view text, bool plus_is_space = false);

// Where a request target leads under a root (see the file comment).
struct Route {
  int status = 200;             // 200, 301, 403 or 404 (400 for a malformed target)
  std::filesystem::path file;   // for 200: the canonical path of the file
  std::string location;         // for 301: the slashed target
  std::string reason;           // for errors: one line for the log
};
// `canonical_root` must be canonical (std::filesystem::canonical).
Route ResolveTarget(const std::filesystem::path& canonical_root, std::string_view target);

// "text/html; charset=utf-8", "application/javascript", "image/jpeg", ...;
// "application/octet-stream" when the extension is unknown.
std::string_view ContentType(const std::filesystem::path& file);

struct AccessLogEntry {
  std::string peer;    // "127.0.0.1:53412"
  std::string method;  // as sent (cut to 16 bytes), "-" when the head was unreadable
  std::string target;  // as sent (cut to 200 bytes)
  int status = 0;
  uint64_t body_bytes = 0;
};
using AccessLog = std::function<void(const AccessLogEntry&)>;

class StaticFileServer {
 public:
  // Binds and starts serving `root` (a directory). Errors: invalid options,
  // root not a directory, address unparsable, non-loopback without
  // allow_remote, bind/listen failures (the address is named).
  static Result<std::unique_ptr<StaticFileServer>> Start(const std::filesystem::path& root,
                                                         const StaticServerOptions& options,
                                                         AccessLog log = nullptr);
  ~StaticFileServer();
  StaticFileServer(const StaticFileServer&) = delete;
  StaticFileServer& operator=(const StaticFileServer&) = delete;

  int port() const;         // the bound port (useful with port 0)
  std::string url() const;  // "http://127.0.0.1:PORT/"
  // Stops accepting, waits for the connections being served. Idempotent.
  void Stop();

 private:
  struct Impl;
  explicit StaticFileServer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace combwatch::http
