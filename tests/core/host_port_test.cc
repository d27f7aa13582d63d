// ParseHostPort: the one HOST:PORT rule of every listening address.
#include <gtest/gtest.h>

#include "core/host_port.h"

namespace combwatch {
namespace {

TEST(HostPort, AcceptsIPv4NamesAndBracketedIPv6) {
  auto a = ParseHostPort("127.0.0.1:9464");
  ASSERT_TRUE(a.ok()) << a.error().message;
  EXPECT_EQ(a->host, "127.0.0.1");
  EXPECT_EQ(a->port, 9464);
  EXPECT_FALSE(a->ipv6);
  auto b = ParseHostPort("[::1]:80");
  ASSERT_TRUE(b.ok()) << b.error().message;
  EXPECT_EQ(b->host, "::1");
  EXPECT_TRUE(b->ipv6);
  EXPECT_EQ(b->ToString(), "[::1]:80");
  auto c = ParseHostPort("robot-pc.local:1");
  ASSERT_TRUE(c.ok());
  EXPECT_EQ(c->host, "robot-pc.local");
  auto any = ParseHostPort("127.0.0.1:0");  // any free port
  ASSERT_TRUE(any.ok());
  EXPECT_EQ(any->port, 0);
  EXPECT_TRUE(ParseHostPort("[fe80::1%eth0]:9464").ok());
}

TEST(HostPort, RefusesWhatIsNotOneAddressAndOnePort) {
  for (const char* bad : {"localhost", ":9464", "::1:80", "[::1]80", "[]:80", "[::1", "127.0.0.1:65536",
                          "127.0.0.1:94x", "127.0.0.1:", "127.0.0.1:-1", "127.0.0.1:http", "a b:1", "host/x:1"}) {
    EXPECT_FALSE(ParseHostPort(bad).ok()) << bad;
  }
  EXPECT_EQ(ParseHostPort("localhost").error().message, "must be host:port (got \"localhost\")");
  EXPECT_EQ(ParseHostPort("::1:80").error().message, "an IPv6 host must be in brackets: [::1]:9464 (got \"::1:80\")");
  EXPECT_EQ(ParseHostPort("h:70000").error().message, "port must be 0..65535 (got \"h:70000\")");
}

}  // namespace
}  // namespace combwatch
