// "HOST:PORT", the one rule for every listening address of the tree (the
// daemon's metrics.bind, the exporter, `combwatch serve --bind`):
//   HOST  an IPv4 address, a host name, or an IPv6 address in brackets
//         ("[::1]:9464"); an IPv6 address without brackets is refused, since
//         its last colon would be taken for the port's;
//   PORT  decimal, 0..65535; 0 asks the system for any free port.
// Errors say what is wrong and quote the text.
#pragma once

#include <cctype>
#include <charconv>
#include <string>
#include <string_view>

#include "core/result.h"

namespace combwatch {

struct HostPort {
  std::string host;    // without the brackets of an IPv6 literal
  int port = 0;
  bool ipv6 = false;   // the host was written in brackets

  // "HOST:PORT" again, with the brackets of an IPv6 host.
  std::string ToString() const { return (ipv6 ? "[" + host + "]" : host) + ":" + std::to_string(port); }
};

inline Result<HostPort> ParseHostPort(std::string_view text) {
  std::string quoted = "\"";  // appended: GCC 12's -Wrestrict misreads "\"" + text
  quoted += text;
  quoted += '"';
  HostPort out;
  std::string_view port;
  if (!text.empty() && text.front() == '[') {
    const size_t close = text.find(']');
    if (close == std::string_view::npos || close < 2 || close + 1 >= text.size() || text[close + 1] != ':')
      return Error{"must be host:port with an IPv6 host in brackets, [::1]:9464 (got " + quoted + ")"};
    out.host = std::string(text.substr(1, close - 1));
    out.ipv6 = true;
    port = text.substr(close + 2);
  } else {
    const size_t colon = text.rfind(':');
    if (colon == std::string_view::npos || colon == 0) return Error{"must be host:port (got " + quoted + ")"};
    out.host = std::string(text.substr(0, colon));
    port = text.substr(colon + 1);
    if (out.host.find(':') != std::string::npos)
      return Error{"an IPv6 host must be in brackets: [::1]:9464 (got " + quoted + ")"};
  }
  for (char c : out.host) {
    const bool ok = std::isalnum(static_cast<unsigned char>(c)) || c == '.' || c == '-' || c == '_' ||
                    (out.ipv6 && (c == ':' || c == '%'));
    if (!ok) return Error{"host has a character that no address or host name has (got " + quoted + ")"};
  }
  int value = -1;
  const auto [end, ec] = std::from_chars(port.data(), port.data() + port.size(), value);
  if (port.empty() || ec != std::errc() || end != port.data() + port.size() || value < 0 || value > 65535)
    return Error{"port must be 0..65535 (got " + quoted + ")"};
  out.port = value;
  return out;
}

}  // namespace combwatch
