// Backoff: the reconnect rule of the daemon's sources.
#include <gtest/gtest.h>

#include "daemon/lifecycle/backoff.h"

namespace combwatch::daemon {
namespace {

using namespace std::chrono_literals;

TEST(Backoff, DoublesToItsCapAndStartsOverOnSuccess) {
  Backoff b;
  const Backoff::Clock::time_point t0{};
  EXPECT_TRUE(b.Due(t0));  // at once
  b.Failed(t0);
  EXPECT_FALSE(b.Due(t0 + 499ms));
  EXPECT_TRUE(b.Due(t0 + 500ms));
  auto t = t0 + 500ms;
  std::vector<long> waits;
  for (int i = 0; i < 9; ++i) {
    waits.push_back(long(b.wait().count()));
    b.Failed(t);
    t += b.wait();
  }
  EXPECT_EQ(waits, (std::vector<long>{1000, 2000, 4000, 8000, 16000, 30000, 30000, 30000, 30000}));
  b.Succeeded();
  EXPECT_EQ(b.wait(), 500ms);
  // A source lost while open is tried again after the current wait, not at once.
  b.Lost(t);
  EXPECT_FALSE(b.Due(t + 100ms));
  EXPECT_TRUE(b.Due(t + 500ms));
}

}  // namespace
}  // namespace combwatch::daemon
