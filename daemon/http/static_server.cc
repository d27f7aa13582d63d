#include "daemon/http/static_server.h"

#include <arpa/inet.h>
#include <fcntl.h>
#include <netdb.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <cctype>
#include <cerrno>
#include <cstring>
#include <list>
#include <mutex>
#include <system_error>
#include <thread>
#include <vector>

#include "core/host_port.h"
#include "core/io/http_status.h"

namespace combwatch::http {
namespace fs = std::filesystem;

namespace {

constexpr size_t kMaxHeadBytes = 8192;
constexpr size_t kChunkBytes = 64 * 1024;

std::string Errno(const std::string& what) { return what + ": " + std::strerror(errno); }

int HexValue(char c) {
  if (c >= '0' && c <= '9') return c - '0';
  if (c >= 'a' && c <= 'f') return c - 'a' + 10;
  if (c >= 'A' && c <= 'F') return c - 'A' + 10;
  return -1;
}

Route Refuse(int status, std::string reason) {
  Route r;
  r.status = status;
  r.reason = std::move(reason);
  return r;
}

// True when `path` is `root` or below it, component by component.
bool Inside(const fs::path& root, const fs::path& path) {
  auto r = root.begin(), p = path.begin();
  for (; r != root.end(); ++r, ++p) {
    if (p == path.end() || *r != *p) return false;
  }
  return true;
}

struct FdCloser {
  int fd = -1;
  explicit FdCloser(int f) : fd(f) {}
  ~FdCloser() {
    if (fd >= 0) ::close(fd);
  }
  FdCloser(const FdCloser&) = delete;
  FdCloser& operator=(const FdCloser&) = delete;
};

bool SendAll(int fd, const char* data, size_t n) {
  while (n > 0) {
    const ssize_t sent = ::send(fd, data, n, MSG_NOSIGNAL);
    if (sent < 0 && errno == EINTR) continue;
    if (sent <= 0) return false;  // includes the SO_SNDTIMEO timeout
    data += sent;
    n -= size_t(sent);
  }
  return true;
}

std::string Head(int status, std::string_view content_type, uint64_t length, const std::string& extra = "") {
  std::string h = "HTTP/1.1 " + std::to_string(status) + " " + HttpReasonPhrase(status) + "\r\n";
  h += "Content-Type: " + std::string(content_type) + "\r\n";
  h += "Content-Length: " + std::to_string(length) + "\r\n";
  // A map folder is rewritten by the next run: never serve a stale pyramid.
  h += "Cache-Control: no-cache\r\n";
  h += "X-Content-Type-Options: nosniff\r\n";
  h += "Connection: close\r\n";
  h += extra;
  h += "\r\n";
  return h;
}

std::string Peer(const sockaddr_storage& addr) {
  char host[INET6_ADDRSTRLEN] = "?";
  int port = 0;
  if (addr.ss_family == AF_INET) {
    const auto* a = reinterpret_cast<const sockaddr_in*>(&addr);
    ::inet_ntop(AF_INET, &a->sin_addr, host, sizeof host);
    port = ntohs(a->sin_port);
    return std::string(host) + ":" + std::to_string(port);
  }
  if (addr.ss_family == AF_INET6) {
    const auto* a = reinterpret_cast<const sockaddr_in6*>(&addr);
    ::inet_ntop(AF_INET6, &a->sin6_addr, host, sizeof host);
    port = ntohs(a->sin6_port);
  }
  // Appended piece by piece: GCC 12's -Wrestrict misreads "[" + host + ...
  std::string peer = "[";
  peer += host;
  peer += "]:";
  peer += std::to_string(port);
  return peer;
}

bool IsLoopback(const sockaddr* addr) {
  if (addr->sa_family == AF_INET) {
    return (ntohl(reinterpret_cast<const sockaddr_in*>(addr)->sin_addr.s_addr) >> 24) == 127;
  }
  if (addr->sa_family == AF_INET6) {
    const in6_addr& a = reinterpret_cast<const sockaddr_in6*>(addr)->sin6_addr;
    if (IN6_IS_ADDR_LOOPBACK(&a)) return true;
    return IN6_IS_ADDR_V4MAPPED(&a) && a.s6_addr[12] == 127;
  }
  return false;
}

// The bind address as getaddrinfo wants it: host and service strings.
struct BindAddress {
  std::string host;  // without brackets
  std::string port;
  bool ipv6_literal = false;
};

Result<BindAddress> SplitBind(const std::string& bind) {
  auto address = ParseHostPort(bind);
  if (!address.ok()) return Error{"bind address " + address.error().message};
  return BindAddress{address->host, std::to_string(address->port), address->ipv6};
}

}  // namespace

bool StaticServerOptions::IsValid(std::string* error) const {
  auto fail = [&](const std::string& what) {
    if (error) *error = what;
    return false;
  };
  auto split = SplitBind(bind);
  if (!split.ok()) return fail(split.error().message);
  if (max_connections < 1 || max_connections > 1024)
    return fail("max_connections must be in 1..1024, got " + std::to_string(max_connections));
  if (io_timeout_ms < 10 || io_timeout_ms > 600000)
    return fail("io_timeout_ms must be in 10..600000, got " + std::to_string(io_timeout_ms));
  return true;
}

Result<RequestLine> ParseRequestLine(std::string_view head) {
  const size_t end = head.find("\r\n");
  const std::string_view line = head.substr(0, end);
  const size_t sp1 = line.find(' ');
  const size_t sp2 = sp1 == std::string_view::npos ? sp1 : line.find(' ', sp1 + 1);
  if (sp1 == std::string_view::npos || sp2 == std::string_view::npos || line.find(' ', sp2 + 1) != line.npos)
    return Error{"request line is not METHOD TARGET VERSION"};
  RequestLine r{std::string(line.substr(0, sp1)), std::string(line.substr(sp1 + 1, sp2 - sp1 - 1)),
                std::string(line.substr(sp2 + 1))};
  if (r.method.empty() || r.target.empty()) return Error{"request line has an empty method or target"};
  for (const char c : r.method)
    if (c < 'A' || c > 'Z') return Error{"method is not an upper-case token"};
  if (r.version != "HTTP/1.0" && r.version != "HTTP/1.1") return Error{"version is not HTTP/1.0 or HTTP/1.1"};
  return r;
}

std::optional<std::string> PercentDecode(std::string_view text, bool plus_is_space) {
  std::string out;
  out.reserve(text.size());
  for (size_t i = 0; i < text.size(); ++i) {
    char c = text[i];
    if (c == '%') {
      const int hi = i + 2 < text.size() ? HexValue(text[i + 1]) : -1;
      const int lo = hi >= 0 ? HexValue(text[i + 2]) : -1;
      if (lo < 0) return std::nullopt;
      c = char(hi * 16 + lo);
      i += 2;
    } else if (c == '+' && plus_is_space) {
      c = ' ';
    }
    out += c;
  }
  return out;
}

Route ResolveTarget(const fs::path& root, std::string_view target) {
  if (target.empty() || target.front() != '/') return Refuse(400, "target is not an absolute path");
  const std::string_view raw_path = target.substr(0, target.find_first_of("?#"));
  const std::optional<std::string> decoded = PercentDecode(raw_path);
  if (!decoded) return Refuse(400, "bad percent escape");
  const std::string& path = *decoded;
  for (const char c : path)
    if (static_cast<unsigned char>(c) < 0x20 || c == 0x7f) return Refuse(400, "control byte in the path");
  fs::path relative;
  size_t start = 1;
  while (start <= path.size()) {
    const size_t slash = path.find('/', start);
    const std::string segment = path.substr(start, slash == std::string::npos ? std::string::npos : slash - start);
    if (segment == "..") return Refuse(403, "'..' would leave the served folder");
    if (!segment.empty() && segment.front() == '.') return Refuse(404, "hidden or '.' segment");
    if (!segment.empty()) relative /= segment;
    if (slash == std::string::npos) break;
    start = slash + 1;
  }
  fs::path file = root / relative;
  std::error_code ec;
  const fs::file_status st = fs::status(file, ec);
  if (ec || !fs::exists(st)) return Refuse(404, "no such file");
  if (fs::is_directory(st)) {
    // A folder that a link leads out of is refused before the redirect,
    // which would tell that it exists.
    if (const fs::path dir = fs::canonical(file, ec); ec || !Inside(root, dir))
      return Refuse(403, "a link leads out of the served folder");
    if (path.back() != '/') {
      Route r;
      r.status = 301;
      r.location = std::string(raw_path) + "/";
      return r;
    }
    file /= "index.html";
  }
  const fs::path canonical = fs::canonical(file, ec);
  if (ec) return Refuse(404, "no such file");
  if (!Inside(root, canonical)) return Refuse(403, "a link leads out of the served folder");
  if (!fs::is_regular_file(canonical, ec)) return Refuse(403, "not a regular file");
  Route r;
  r.file = canonical;
  return r;
}

std::string_view ContentType(const fs::path& file) {
  std::string ext = file.extension().string();
  std::transform(ext.begin(), ext.end(), ext.begin(), [](unsigned char c) { return char(std::tolower(c)); });
  static constexpr std::pair<std::string_view, std::string_view> kTypes[] = {
      {".html", "text/html; charset=utf-8"}, {".htm", "text/html; charset=utf-8"},
      {".js", "text/javascript; charset=utf-8"}, {".mjs", "text/javascript; charset=utf-8"},
      {".css", "text/css; charset=utf-8"}, {".json", "application/json"},
      {".dzi", "application/xml"}, {".xml", "application/xml"},
      {".png", "image/png"}, {".jpg", "image/jpeg"}, {".jpeg", "image/jpeg"},
      {".webp", "image/webp"}, {".svg", "image/svg+xml"}, {".ico", "image/x-icon"},
      {".tif", "image/tiff"}, {".tiff", "image/tiff"},
      {".csv", "text/csv; charset=utf-8"}, {".txt", "text/plain; charset=utf-8"},
      {".md", "text/plain; charset=utf-8"}, {".log", "text/plain; charset=utf-8"},
      {".map", "application/json"}, {".wasm", "application/wasm"},
  };
  for (const auto& [e, type] : kTypes)
    if (ext == e) return type;
  return "application/octet-stream";
}

// ---------------------------------------------------------------------------

struct StaticFileServer::Impl {
  fs::path root;
  StaticServerOptions options;
  AccessLog log;
  std::mutex log_mutex;
  int listen_fd = -1;
  int stop_fd = -1;  // eventfd: written by Stop()
  int port = 0;
  std::string host_for_url;
  std::thread acceptor;
  std::atomic<bool> stopped{false};

  struct Connection {
    std::thread thread;
    std::shared_ptr<std::atomic<bool>> done;
  };
  std::list<Connection> connections;  // accept thread only

  void Log(const AccessLogEntry& e) {
    if (!log) return;
    std::lock_guard<std::mutex> lock(log_mutex);
    log(e);
  }

  void Reap(bool all) {
    for (auto it = connections.begin(); it != connections.end();) {
      if (all || it->done->load()) {
        it->thread.join();
        it = connections.erase(it);
      } else {
        ++it;
      }
    }
  }

  void AcceptLoop() {
    while (true) {
      pollfd fds[2] = {{listen_fd, POLLIN, 0}, {stop_fd, POLLIN, 0}};
      const int n = ::poll(fds, 2, 1000);
      if (n < 0 && errno != EINTR) break;
      if (fds[1].revents) break;
      Reap(false);
      if (n <= 0 || !(fds[0].revents & POLLIN)) continue;
      sockaddr_storage peer{};
      socklen_t len = sizeof peer;
      const int fd = ::accept4(listen_fd, reinterpret_cast<sockaddr*>(&peer), &len, SOCK_CLOEXEC);
      if (fd < 0) continue;
      timeval tv{options.io_timeout_ms / 1000, (options.io_timeout_ms % 1000) * 1000};
      ::setsockopt(fd, SOL_SOCKET, SO_RCVTIMEO, &tv, sizeof tv);
      ::setsockopt(fd, SOL_SOCKET, SO_SNDTIMEO, &tv, sizeof tv);
      if (connections.size() >= size_t(options.max_connections)) {
        FdCloser closer(fd);
        const std::string body = "busy\n";
        const std::string head = Head(503, "text/plain; charset=utf-8", body.size());
        SendAll(fd, (head + body).data(), head.size() + body.size());
        Log({Peer(peer), "-", "-", 503, body.size()});
        continue;
      }
      auto done = std::make_shared<std::atomic<bool>>(false);
      connections.push_back({std::thread([this, fd, peer, done] {
                               Serve(fd, Peer(peer));
                               done->store(true);
                             }),
                             done});
    }
    Reap(true);
  }

  void Serve(int fd, const std::string& peer) {
    FdCloser closer(fd);
    std::string head;
    char buffer[2048];
    size_t end = std::string::npos;
    while ((end = head.find("\r\n\r\n")) == std::string::npos) {
      if (head.size() > kMaxHeadBytes) break;
      const ssize_t got = ::recv(fd, buffer, sizeof buffer, 0);
      if (got < 0 && errno == EINTR) continue;
      if (got < 0 && (errno == EAGAIN || errno == EWOULDBLOCK))
        return Reply(fd, peer, "-", "-", 408, "request timed out\n");
      if (got <= 0) return;  // the client went away
      head.append(buffer, size_t(got));
    }
    if (end == std::string::npos || end + 4 > kMaxHeadBytes)
      return Reply(fd, peer, "-", "-", 431, "request head too large\n");
    auto line = ParseRequestLine(head);
    if (!line.ok()) return Reply(fd, peer, "-", "-", 400, line.error().message + "\n");
    const std::string method = line->method.substr(0, 16), target = line->target.substr(0, 200);
    if (line->method != "GET" && line->method != "HEAD")
      return Reply(fd, peer, method, target, 405, "only GET and HEAD\n", "Allow: GET, HEAD\r\n");
    const bool body = line->method == "GET";
    const Route route = ResolveTarget(root, line->target);
    if (route.status == 301)
      return Reply(fd, peer, method, target, 301, "see " + route.location + "\n", "Location: " + route.location + "\r\n",
                   body);
    if (route.status != 200) return Reply(fd, peer, method, target, route.status, route.reason + "\n", "", body);
    const int file = ::open(route.file.c_str(), O_RDONLY | O_CLOEXEC);
    if (file < 0) return Reply(fd, peer, method, target, 404, "cannot open\n", "", body);
    FdCloser file_closer(file);
    struct stat st {};
    if (::fstat(file, &st) != 0 || !S_ISREG(st.st_mode)) return Reply(fd, peer, method, target, 403, "not a file\n", "", body);
    const std::string h = Head(200, ContentType(route.file), uint64_t(st.st_size));
    if (!SendAll(fd, h.data(), h.size())) return;
    uint64_t sent = 0;
    if (body) {
      std::vector<char> chunk(kChunkBytes);
      while (true) {
        const ssize_t n = ::read(file, chunk.data(), chunk.size());
        if (n < 0 && errno == EINTR) continue;
        if (n <= 0) break;
        if (!SendAll(fd, chunk.data(), size_t(n))) break;
        sent += uint64_t(n);
      }
    }
    Log({peer, method, target, 200, sent});
  }

  void Reply(int fd, const std::string& peer, const std::string& method, const std::string& target, int status,
             const std::string& text, const std::string& extra = "", bool body = true) {
    const std::string h = Head(status, "text/plain; charset=utf-8", text.size(), extra);
    std::string out = h;
    if (body) out += text;
    SendAll(fd, out.data(), out.size());
    Log({peer, method, target, status, body ? text.size() : 0});
  }
};

StaticFileServer::StaticFileServer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

StaticFileServer::~StaticFileServer() { Stop(); }

Result<std::unique_ptr<StaticFileServer>> StaticFileServer::Start(const fs::path& root,
                                                                  const StaticServerOptions& options, AccessLog log) {
  std::string why;
  if (!options.IsValid(&why)) return Error{"serve: " + why};
  std::error_code ec;
  if (!fs::is_directory(root, ec)) return Error::At(root.string(), 0, "not a directory");
  auto impl = std::make_unique<Impl>();
  impl->root = fs::canonical(root, ec);
  if (ec) return Error::At(root.string(), 0, ec.message());
  impl->options = options;
  impl->log = std::move(log);

  auto split = SplitBind(options.bind);
  if (!split.ok()) return split.error();
  addrinfo hints{};
  hints.ai_family = AF_UNSPEC;
  hints.ai_socktype = SOCK_STREAM;
  hints.ai_flags = AI_PASSIVE | AI_NUMERICSERV;
  addrinfo* found = nullptr;
  if (const int rc = ::getaddrinfo(split->host.c_str(), split->port.c_str(), &hints, &found); rc != 0)
    return Error{"serve: " + options.bind + ": " + ::gai_strerror(rc)};
  std::unique_ptr<addrinfo, decltype(&::freeaddrinfo)> addresses(found, &::freeaddrinfo);
  const addrinfo* address = found;
  if (!IsLoopback(address->ai_addr) && !options.allow_remote)
    return Error{"serve: " + options.bind + " is not a loopback address: it would expose " + root.string() +
                 " to the network (allow it explicitly: --allow-remote)"};
  const int fd = ::socket(address->ai_family, address->ai_socktype | SOCK_CLOEXEC, address->ai_protocol);
  if (fd < 0) return Error{"serve: " + Errno("socket")};
  FdCloser listen_closer(fd);
  const int one = 1;
  ::setsockopt(fd, SOL_SOCKET, SO_REUSEADDR, &one, sizeof one);
  if (::bind(fd, address->ai_addr, address->ai_addrlen) != 0)
    return Error{"serve: " + Errno("cannot bind " + options.bind)};
  if (::listen(fd, 64) != 0) return Error{"serve: " + Errno("cannot listen on " + options.bind)};
  sockaddr_storage bound{};
  socklen_t len = sizeof bound;
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&bound), &len);
  impl->port = bound.ss_family == AF_INET6 ? ntohs(reinterpret_cast<sockaddr_in6*>(&bound)->sin6_port)
                                           : ntohs(reinterpret_cast<sockaddr_in*>(&bound)->sin_port);
  impl->host_for_url = split->ipv6_literal ? "[" + split->host + "]" : split->host;
  impl->stop_fd = ::eventfd(0, EFD_CLOEXEC);
  if (impl->stop_fd < 0) return Error{"serve: " + Errno("eventfd")};
  impl->listen_fd = fd;
  listen_closer.fd = -1;
  Impl* raw = impl.get();
  impl->acceptor = std::thread([raw] { raw->AcceptLoop(); });
  return std::unique_ptr<StaticFileServer>(new StaticFileServer(std::move(impl)));
}

int StaticFileServer::port() const { return impl_->port; }

std::string StaticFileServer::url() const {
  return "http://" + impl_->host_for_url + ":" + std::to_string(impl_->port) + "/";
}

void StaticFileServer::Stop() {
  if (!impl_ || impl_->stopped.exchange(true)) return;
  const uint64_t one = 1;
  if (::write(impl_->stop_fd, &one, sizeof one) < 0) {
    // The eventfd cannot be full after one write; the poll timeout ends the loop regardless.
  }
  if (impl_->acceptor.joinable()) impl_->acceptor.join();
  ::close(impl_->listen_fd);
  ::close(impl_->stop_fd);
}

}  // namespace combwatch::http
