// The static file server of `combwatch serve`: request parsing, the mapping
// of targets to files (no escapes), content types, and a live server on a
// free loopback port answered over real sockets.
#include <fstream>
#include <mutex>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "daemon/http/static_server.h"
#include "tests/tests_common.h"

namespace combwatch::http {
namespace {
namespace fs = std::filesystem;

void WriteFile(const fs::path& p, const std::string& text) {
  fs::create_directories(p.parent_path());
  std::ofstream(p, std::ios::binary) << text;
}

// root/ with index.html, a/b.js, a/index.html, .hidden/x, link-out -> ../secret.txt
struct Tree {
  fs::path base, root;
  Tree() {
    base = testing::TempDir("http-tree");
    root = base / "root";
    WriteFile(root / "index.html", "<p>hi</p>");
    WriteFile(root / "a" / "b.js", "var x = 1;");
    WriteFile(root / "a" / "index.html", "sub");
    WriteFile(root / "mosaic.dzi", "<?xml version=\"1.0\"?>");
    WriteFile(root / ".hidden" / "x", "no");
    WriteFile(root / "with space.txt", "spaced");
    WriteFile(base / "secret.txt", "secret");
    fs::create_symlink(base / "secret.txt", root / "link-out");
    fs::create_symlink(root / "a" / "b.js", root / "link-in.js");
    root = fs::canonical(root);
  }
};

TEST(RequestLine, Parses) {
  auto r = ParseRequestLine("GET /a/b?x=1 HTTP/1.1\r\nHost: x\r\n\r\n");
  ASSERT_TRUE(r.ok()) << r.error().message;
  EXPECT_EQ(r->method, "GET");
  EXPECT_EQ(r->target, "/a/b?x=1");
  EXPECT_EQ(r->version, "HTTP/1.1");
  EXPECT_FALSE(ParseRequestLine("GET /a\r\n\r\n").ok());
  EXPECT_FALSE(ParseRequestLine("GET /a HTTP/2\r\n\r\n").ok());
  EXPECT_FALSE(ParseRequestLine("get /a HTTP/1.1\r\n\r\n").ok());
  EXPECT_FALSE(ParseRequestLine("GET  /a HTTP/1.1\r\n\r\n").ok());
  EXPECT_FALSE(ParseRequestLine("GET /a HTTP/1.1 extra\r\n\r\n").ok());
}

TEST(ResolveTarget, ServesFilesAndIndexes) {
  Tree t;
  EXPECT_EQ(ResolveTarget(t.root, "/").file, t.root / "index.html");
  EXPECT_EQ(ResolveTarget(t.root, "/index.html?cache=1#top").file, t.root / "index.html");
  EXPECT_EQ(ResolveTarget(t.root, "/a/b.js").file, t.root / "a" / "b.js");
  EXPECT_EQ(ResolveTarget(t.root, "//a//b.js").file, t.root / "a" / "b.js");
  EXPECT_EQ(ResolveTarget(t.root, "/a/").file, t.root / "a" / "index.html");
  EXPECT_EQ(ResolveTarget(t.root, "/with%20space.txt").file, t.root / "with space.txt");
  const Route redirect = ResolveTarget(t.root, "/a?x");
  EXPECT_EQ(redirect.status, 301);
  EXPECT_EQ(redirect.location, "/a/");
  // A link that stays inside the folder is followed.
  EXPECT_EQ(ResolveTarget(t.root, "/link-in.js").file, t.root / "a" / "b.js");
}

TEST(ResolveTarget, NothingEscapesTheRoot) {
  Tree t;
  for (const char* target : {"/../secret.txt", "/a/../../secret.txt", "/%2e%2e/secret.txt", "/a/%2E%2E/%2e%2e/secret.txt",
                             "/..%2fsecret.txt"}) {
    const Route r = ResolveTarget(t.root, target);
    EXPECT_EQ(r.status, 403) << target;
    EXPECT_TRUE(r.file.empty()) << target;
  }
  EXPECT_EQ(ResolveTarget(t.root, "/link-out").status, 403);
  EXPECT_EQ(ResolveTarget(t.root, "/.hidden/x").status, 404);
  EXPECT_EQ(ResolveTarget(t.root, "/./index.html").status, 404);
  EXPECT_EQ(ResolveTarget(t.root, "/missing.png").status, 404);
  EXPECT_EQ(ResolveTarget(t.root, "/a%00.js").status, 400);
  EXPECT_EQ(ResolveTarget(t.root, "/a%0d%0aX: y").status, 400);
  EXPECT_EQ(ResolveTarget(t.root, "/%zz").status, 400);
  EXPECT_EQ(ResolveTarget(t.root, "/%4").status, 400);
  EXPECT_EQ(ResolveTarget(t.root, "index.html").status, 400);
  EXPECT_EQ(ResolveTarget(t.root, "http://example.com/index.html").status, 400);
}

TEST(ContentType, ByExtension) {
  EXPECT_EQ(ContentType("index.html"), "text/html; charset=utf-8");
  EXPECT_EQ(ContentType("openseadragon.min.js"), "text/javascript; charset=utf-8");
  EXPECT_EQ(ContentType("mosaic.dzi"), "application/xml");
  EXPECT_EQ(ContentType("0_0.jpg"), "image/jpeg");
  EXPECT_EQ(ContentType("PREVIEW.PNG"), "image/png");
  EXPECT_EQ(ContentType("poses.csv"), "text/csv; charset=utf-8");
  EXPECT_EQ(ContentType("report.json"), "application/json");
  EXPECT_EQ(ContentType("frame.raw"), "application/octet-stream");
}

TEST(Options, Validate) {
  std::string why;
  StaticServerOptions o;
  EXPECT_TRUE(o.IsValid(&why)) << why;
  for (const char* bind : {"127.0.0.1", ":80", "127.0.0.1:99999", "127.0.0.1:http", "::1:80", "[::1]80"}) {
    o.bind = bind;
    EXPECT_FALSE(o.IsValid(&why)) << bind;
  }
  o.bind = "[::1]:0";
  EXPECT_TRUE(o.IsValid(&why)) << why;
  o.max_connections = 0;
  EXPECT_FALSE(o.IsValid(&why));
}

TEST(Server, RefusesNonLoopbackUnlessAllowed) {
  Tree t;
  StaticServerOptions o;
  o.bind = "0.0.0.0:0";
  auto refused = StaticFileServer::Start(t.root, o);
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(refused.error().message.find("--allow-remote"), std::string::npos) << refused.error().message;
  EXPECT_FALSE(StaticFileServer::Start(t.base / "nosuch", StaticServerOptions{"127.0.0.1:0"}).ok());
  EXPECT_FALSE(StaticFileServer::Start(t.root / "index.html", StaticServerOptions{"127.0.0.1:0"}).ok());
}

struct Response {
  int status = 0;
  std::string head, body;
};

Response Parse(const std::string& raw) {
  Response r;
  const size_t end = raw.find("\r\n\r\n");
  if (end == std::string::npos || raw.size() < 12) return r;
  r.head = raw.substr(0, end);
  r.body = raw.substr(end + 4);
  r.status = std::stoi(raw.substr(9, 3));
  return r;
}

TEST(Server, AnswersOverSockets) {
  Tree t;
  std::string big(300000, 'x');
  for (size_t i = 0; i < big.size(); ++i) big[i] = char('a' + i % 26);
  WriteFile(t.root / "big.jpg", big);
  std::mutex m;
  std::vector<AccessLogEntry> log;
  auto server = StaticFileServer::Start(t.root, StaticServerOptions{"127.0.0.1:0"}, [&](const AccessLogEntry& e) {
    std::lock_guard<std::mutex> lock(m);
    log.push_back(e);
  });
  ASSERT_TRUE(server.ok()) << server.error().message;
  const int port = (*server)->port();
  ASSERT_GT(port, 0);
  EXPECT_EQ((*server)->url(), "http://127.0.0.1:" + std::to_string(port) + "/");

  Response index = Parse(testing::RawHttp(port, "GET / HTTP/1.1\r\nHost: x\r\n\r\n"));
  EXPECT_EQ(index.status, 200);
  EXPECT_EQ(index.body, "<p>hi</p>");
  EXPECT_NE(index.head.find("Content-Type: text/html; charset=utf-8"), std::string::npos);
  EXPECT_NE(index.head.find("Content-Length: 9"), std::string::npos);

  Response file = Parse(testing::RawHttp(port, "GET /big.jpg HTTP/1.0\r\n\r\n"));
  EXPECT_EQ(file.status, 200);
  EXPECT_EQ(file.body, big);
  EXPECT_NE(file.head.find("Content-Type: image/jpeg"), std::string::npos);

  Response head = Parse(testing::RawHttp(port, "HEAD /mosaic.dzi HTTP/1.1\r\n\r\n"));
  EXPECT_EQ(head.status, 200);
  EXPECT_TRUE(head.body.empty());
  EXPECT_NE(head.head.find("Content-Type: application/xml"), std::string::npos);

  Response post = Parse(testing::RawHttp(port, "POST /index.html HTTP/1.1\r\nContent-Length: 0\r\n\r\n"));
  EXPECT_EQ(post.status, 405);
  EXPECT_NE(post.head.find("Allow: GET, HEAD"), std::string::npos);
  EXPECT_EQ(Parse(testing::RawHttp(port, "GET /../secret.txt HTTP/1.1\r\n\r\n")).status, 403);
  EXPECT_EQ(Parse(testing::RawHttp(port, "GET /link-out HTTP/1.1\r\n\r\n")).status, 403);
  EXPECT_EQ(Parse(testing::RawHttp(port, "GET /nosuch HTTP/1.1\r\n\r\n")).status, 404);
  EXPECT_EQ(Parse(testing::RawHttp(port, "BREW\r\n\r\n")).status, 400);
  Response redirect = Parse(testing::RawHttp(port, "GET /a HTTP/1.1\r\n\r\n"));
  EXPECT_EQ(redirect.status, 301);
  EXPECT_NE(redirect.head.find("Location: /a/"), std::string::npos);
  EXPECT_EQ(Parse(testing::RawHttp(port, "GET /" + std::string(9000, 'a') + " HTTP/1.1\r\n\r\n")).status, 431);

  (*server)->Stop();
  std::lock_guard<std::mutex> lock(m);
  ASSERT_EQ(log.size(), 10u);
  EXPECT_EQ(log[0].method, "GET");
  EXPECT_EQ(log[0].target, "/");
  EXPECT_EQ(log[0].status, 200);
  EXPECT_EQ(log[1].body_bytes, big.size());
  EXPECT_EQ(log[0].peer.rfind("127.0.0.1:", 0), 0u);
  // Stopped: nobody answers any more.
  EXPECT_TRUE(testing::RawHttp(port, "GET / HTTP/1.1\r\n\r\n").empty());
}

TEST(Server, SilentClientTimesOut) {
  Tree t;
  StaticServerOptions o{"127.0.0.1:0"};
  o.io_timeout_ms = 200;
  auto server = StaticFileServer::Start(t.root, o);
  ASSERT_TRUE(server.ok()) << server.error().message;
  // A head that never ends: the server answers 408 after the timeout.
  EXPECT_EQ(Parse(testing::RawHttp((*server)->port(), "GET / HTTP/1.1\r\n")).status, 408);
}

}  // namespace
}  // namespace combwatch::http
