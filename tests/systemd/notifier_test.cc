#include "daemon/systemd/notifier.h"

#include <sys/wait.h>
#include <time.h>
#include <unistd.h>

#include <cstdlib>
#include <filesystem>
#include <thread>

#include <gtest/gtest.h>

#include "tests/support/notify_listener.h"

namespace combwatch::daemon {
namespace {

using namespace std::chrono_literals;
using testing::NotifyListener;
using testing::NotifyMessage;

// Sets the variables systemd gives a Type=notify service for one test and
// restores them after.
class ServiceEnvironment {
 public:
  ServiceEnvironment() {
    for (const char* name : {"NOTIFY_SOCKET", "WATCHDOG_USEC", "WATCHDOG_PID"}) {
      const char* v = std::getenv(name);
      saved_.emplace_back(name, v ? std::optional<std::string>(v) : std::nullopt);
      unsetenv(name);
    }
  }
  ~ServiceEnvironment() {
    for (const auto& [name, value] : saved_) {
      if (value) setenv(name.c_str(), value->c_str(), 1);
      else unsetenv(name.c_str());
    }
  }
  void Set(const char* name, const std::string& value) { setenv(name, value.c_str(), 1); }

 private:
  std::vector<std::pair<std::string, std::optional<std::string>>> saved_;
};

std::unique_ptr<NotifyListener> Listen(NotifyListener::Address address = NotifyListener::Address::kAbstract) {
  auto l = NotifyListener::Create(address);
  EXPECT_TRUE(l.ok()) << l.error().message;
  return l.ok() ? std::move(l).value() : nullptr;
}

TEST(Notifier, OutsideSystemdEverythingIsANoOp) {
  ServiceEnvironment env;
  Notifier n;
  EXPECT_FALSE(n.enabled());
  EXPECT_FALSE(n.WatchdogTimeout().has_value());
  EXPECT_EQ(n.WatchdogPeriod(), 0us);
  EXPECT_TRUE(n.Ready("up").ok());
  EXPECT_TRUE(n.SetStatus("idle").ok());
  EXPECT_TRUE(n.Watchdog().ok());
  EXPECT_TRUE(n.WatchdogIfDue().ok());
  EXPECT_TRUE(n.Reloading().ok());
  EXPECT_TRUE(n.Stopping().ok());
  EXPECT_TRUE(n.ExtendTimeout(std::chrono::seconds(1)).ok());
}

TEST(Notifier, SendsTheLifecycleToTheManagerSocket) {
  for (auto address : {NotifyListener::Address::kAbstract, NotifyListener::Address::kPath}) {
    ServiceEnvironment env;
    auto listener = Listen(address);
    ASSERT_TRUE(listener);
    env.Set("NOTIFY_SOCKET", listener->socket_name());
    Notifier n;
    ASSERT_TRUE(n.enabled());

    ASSERT_TRUE(n.Ready("recording: idle\nwaiting").ok());
    ASSERT_TRUE(n.SetStatus("scan hive0-A running").ok());
    struct timespec before {};
    clock_gettime(CLOCK_MONOTONIC, &before);
    ASSERT_TRUE(n.Reloading().ok());
    ASSERT_TRUE(n.Ready().ok());
    ASSERT_TRUE(n.Stopping("parking scan").ok());
    ASSERT_TRUE(n.ExtendTimeout(std::chrono::seconds(30)).ok());

    std::optional<NotifyMessage> ready = listener->Next(2s);
    ASSERT_TRUE(ready);
    EXPECT_EQ(ready->text, "READY=1\nSTATUS=recording: idle waiting");
    EXPECT_EQ(ready->sender_pid, ::getpid()) << "NotifyAccess=main checks the sender";
    EXPECT_GT(ready->received_ns, 0);

    std::optional<NotifyMessage> status = listener->Next(2s);
    ASSERT_TRUE(status);
    EXPECT_TRUE(status->Has("STATUS", "scan hive0-A running"));

    std::optional<NotifyMessage> reloading = listener->Next(2s);
    ASSERT_TRUE(reloading);
    EXPECT_TRUE(reloading->Has("RELOADING", "1"));
    ASSERT_EQ(reloading->fields.count("MONOTONIC_USEC"), 1u);
    const int64_t usec = std::stoll(reloading->fields.at("MONOTONIC_USEC"));
    const int64_t before_usec = int64_t(before.tv_sec) * 1000000 + before.tv_nsec / 1000;
    EXPECT_GE(usec, before_usec);
    EXPECT_LT(usec, before_usec + 60 * 1000000LL);

    std::optional<NotifyMessage> ready_again = listener->Next(2s);
    ASSERT_TRUE(ready_again);
    EXPECT_EQ(ready_again->text, "READY=1");

    std::optional<NotifyMessage> stopping = listener->Next(2s);
    ASSERT_TRUE(stopping);
    EXPECT_TRUE(stopping->Has("STOPPING", "1"));
    EXPECT_TRUE(stopping->Has("STATUS", "parking scan"));

    std::optional<NotifyMessage> extend = listener->Next(2s);
    ASSERT_TRUE(extend);
    EXPECT_EQ(extend->text, "EXTEND_TIMEOUT_USEC=30000000");

    EXPECT_FALSE(listener->Next(20ms)) << "nothing else was sent";
    EXPECT_EQ(listener->messages().size(), 6u);
  }
}

TEST(Notifier, WatchdogIsPacedAtHalfTheTimeout) {
  ServiceEnvironment env;
  auto listener = Listen();
  ASSERT_TRUE(listener);
  env.Set("NOTIFY_SOCKET", listener->socket_name());
  env.Set("WATCHDOG_USEC", "200000");
  env.Set("WATCHDOG_PID", std::to_string(::getpid()));
  Notifier n;
  ASSERT_TRUE(n.WatchdogTimeout().has_value());
  EXPECT_EQ(*n.WatchdogTimeout(), 200ms);
  EXPECT_EQ(n.WatchdogPeriod(), 100ms);

  // The loop calls it on every iteration; it sends once per period.
  const Notifier::Clock::time_point t0{};
  for (auto t : {0ms, 10ms, 99ms, 100ms, 150ms, 199ms, 200ms, 260ms, 299ms, 300ms}) {
    ASSERT_TRUE(n.WatchdogIfDue(t0 + t).ok());
  }
  const auto& all = listener->Drain();
  // Sent at 0, 100, 200 and 300 ms.
  ASSERT_EQ(all.size(), 4u);
  for (const NotifyMessage& m : all) EXPECT_EQ(m.text, "WATCHDOG=1");
}

TEST(Notifier, WatchdogCadenceOnTheWire) {
  // Real time, short: a loop spinning every millisecond must not ping more
  // often than the period; the listener's kernel receive times show it.
  ServiceEnvironment env;
  auto listener = Listen();
  ASSERT_TRUE(listener);
  env.Set("NOTIFY_SOCKET", listener->socket_name());
  env.Set("WATCHDOG_USEC", "60000");
  Notifier n;
  ASSERT_EQ(n.WatchdogPeriod(), 30ms);
  const auto start = Notifier::Clock::now();
  const auto give_up = start + 5s;  // only a stalled machine gets here
  while (listener->Drain().size() < 5 && Notifier::Clock::now() < give_up) {
    ASSERT_TRUE(n.WatchdogIfDue().ok());
    std::this_thread::sleep_for(1ms);
  }
  const auto elapsed = Notifier::Clock::now() - start;
  const auto& all = listener->Drain();
  ASSERT_GE(all.size(), 2u);
  EXPECT_LE(all.size(), size_t(elapsed / 30ms) + 1);
  // The exact pacing is tested on injected clocks above; on the wire, a
  // receive time can lag its send by a scheduling delay on a loaded machine,
  // so a gap is only held to half the period: still 15 x what a loop that
  // pinged on every 1 ms iteration would show.
  for (size_t i = 1; i < all.size(); ++i) {
    const int64_t gap_ns = all[i].received_ns - all[i - 1].received_ns;
    EXPECT_GE(gap_ns, 15'000'000) << "ping " << i;
  }
}

TEST(Notifier, WatchdogForAnotherPidIsOff) {
  ServiceEnvironment env;
  auto listener = Listen();
  ASSERT_TRUE(listener);
  env.Set("NOTIFY_SOCKET", listener->socket_name());
  env.Set("WATCHDOG_USEC", "200000");
  env.Set("WATCHDOG_PID", std::to_string(::getpid() + 1));
  Notifier n;
  EXPECT_TRUE(n.enabled());
  EXPECT_FALSE(n.WatchdogTimeout().has_value());
  EXPECT_TRUE(n.Watchdog().ok());
  EXPECT_TRUE(listener->Drain().empty());
}

TEST(Notifier, ALostManagerSocketIsAnErrorNamingIt) {
  ServiceEnvironment env;
  env.Set("NOTIFY_SOCKET", "/nonexistent/notify");
  Notifier n;
  ASSERT_TRUE(n.enabled());
  Status st = n.Ready();
  ASSERT_FALSE(st.ok());
  EXPECT_EQ(st.error().message, "sd_notify to /nonexistent/notify: No such file or directory");
}

TEST(NotifyListener, SeesTheSenderPidOfAChildAndWaitsForAField) {
  ServiceEnvironment env;
  auto listener = Listen();
  ASSERT_TRUE(listener);
  env.Set("NOTIFY_SOCKET", listener->socket_name());
  const pid_t child = ::fork();
  ASSERT_GE(child, 0);
  if (child == 0) {
    Notifier n;
    const bool ok = n.SetStatus("starting").ok() && n.Ready("up").ok();
    ::_exit(ok ? 0 : 1);
  }
  std::optional<NotifyMessage> ready = listener->WaitFor("READY", "1", 5s);
  int status = 0;
  ASSERT_EQ(::waitpid(child, &status, 0), child);
  EXPECT_TRUE(WIFEXITED(status) && WEXITSTATUS(status) == 0);
  ASSERT_TRUE(ready);
  EXPECT_EQ(ready->sender_pid, child);
  EXPECT_TRUE(ready->Has("STATUS", "up"));
  // WaitFor skipped the STATUS message but kept it.
  ASSERT_EQ(listener->messages().size(), 2u);
  EXPECT_TRUE(listener->messages()[0].Has("STATUS", "starting"));
  EXPECT_FALSE(listener->WaitFor("STOPPING", "1", 20ms));
}

TEST(NotifyListener, APathSocketIsRemovedWithTheListener) {
  std::string path;
  {
    auto listener = Listen(NotifyListener::Address::kPath);
    ASSERT_TRUE(listener);
    path = listener->socket_name();
    ASSERT_EQ(path.front(), '/');
    EXPECT_TRUE(std::filesystem::exists(path));
  }
  EXPECT_FALSE(std::filesystem::exists(path));
  EXPECT_FALSE(std::filesystem::exists(std::filesystem::path(path).parent_path()));
}

}  // namespace
}  // namespace combwatch::daemon
