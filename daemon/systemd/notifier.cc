#include "daemon/systemd/notifier.h"

#include <time.h>

#include <cstdlib>
#include <cstring>

#include <systemd/sd-daemon.h>

namespace combwatch::daemon {

std::string SanitizeStatus(const std::string& status) {
  std::string out = status;
  for (char& c : out) {
    if (c == '\n' || c == '\r') c = ' ';
  }
  return out;
}

Notifier::Notifier() {
  const char* socket = std::getenv("NOTIFY_SOCKET");
  enabled_ = socket != nullptr && *socket != '\0';
  uint64_t usec = 0;
  // > 0 only when $WATCHDOG_USEC is set and $WATCHDOG_PID (if set) is us.
  if (enabled_ && sd_watchdog_enabled(0, &usec) > 0 && usec > 0) {
    watchdog_timeout_ = std::chrono::microseconds(static_cast<int64_t>(usec));
  }
}

std::chrono::microseconds Notifier::WatchdogPeriod() const {
  return watchdog_timeout_ ? *watchdog_timeout_ / 2 : std::chrono::microseconds(0);
}

Status Notifier::Send(const std::string& state) {
  if (!enabled_) return Status::Ok();
  const int rc = sd_notify(0, state.c_str());
  if (rc < 0) {
    const char* socket = std::getenv("NOTIFY_SOCKET");
    return Error{std::string("sd_notify to ") + (socket ? socket : "$NOTIFY_SOCKET") + ": " + std::strerror(-rc)};
  }
  return Status::Ok();
}

Status Notifier::Ready(const std::string& status) {
  std::string state = "READY=1";
  if (!status.empty()) state += "\nSTATUS=" + SanitizeStatus(status);
  return Send(state);
}

Status Notifier::SetStatus(const std::string& status) { return Send("STATUS=" + SanitizeStatus(status)); }

Status Notifier::Reloading() {
  // systemd >= 253 wants MONOTONIC_USEC with RELOADING=1 (Type=notify-reload);
  // 252 ignores the field, so sending it always is right for both.
  struct timespec ts {};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  const uint64_t usec = static_cast<uint64_t>(ts.tv_sec) * 1000000u + static_cast<uint64_t>(ts.tv_nsec) / 1000u;
  return Send("RELOADING=1\nMONOTONIC_USEC=" + std::to_string(usec));
}

Status Notifier::Stopping(const std::string& status) {
  std::string state = "STOPPING=1";
  if (!status.empty()) state += "\nSTATUS=" + SanitizeStatus(status);
  return Send(state);
}

Status Notifier::ExtendTimeout(std::chrono::microseconds d) {
  return Send("EXTEND_TIMEOUT_USEC=" + std::to_string(d.count() > 0 ? d.count() : 0));
}

Status Notifier::Watchdog() {
  if (!watchdog_timeout_) return Status::Ok();
  last_watchdog_ = Clock::now();
  return Send("WATCHDOG=1");
}

Status Notifier::WatchdogIfDue(Clock::time_point now) {
  if (!watchdog_timeout_) return Status::Ok();
  if (last_watchdog_ && now - *last_watchdog_ < WatchdogPeriod()) return Status::Ok();
  last_watchdog_ = now;
  return Send("WATCHDOG=1");
}

}  // namespace combwatch::daemon
