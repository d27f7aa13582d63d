// A tiny blocking HTTP/1.0 client for loopback tests: one request per
// connection, the whole response read until the server closes. Not for
// production use (no TLS, no chunked encoding beyond what HTTP/1.0 servers send).
#pragma once

#include <map>
#include <string>

#include "core/result.h"

namespace combwatch::testing {

struct HttpResponse {
  int status = 0;
  std::map<std::string, std::string> headers;  // lower-case names
  std::string body;
};

// method "GET", "POST", ...; target "/metrics?x=1". Error: connect / read failed.
Result<HttpResponse> HttpRequest(const std::string& host, int port, const std::string& method,
                                 const std::string& target, const std::string& body = "", int timeout_ms = 5000);

// Percent-encodes a query parameter value.
std::string UrlEncode(const std::string& value);

}  // namespace combwatch::testing
