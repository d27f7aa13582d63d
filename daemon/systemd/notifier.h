// The service manager protocol (sd_notify(3)) for a Type=notify unit.
//
// The Notifier reads $NOTIFY_SOCKET and the watchdog settings
// ($WATCHDOG_USEC / $WATCHDOG_PID, through sd_watchdog_enabled) once, at
// construction; the environment is left as it is (a child the daemon starts,
// such as the mapping worker, is a different pid and systemd ignores it
// under NotifyAccess=main). Without $NOTIFY_SOCKET (not started by systemd,
// or a plain test run) every call is a successful no-op.
//
// The daemon's states, in order:
//   Ready("...")      READY=1 (+ STATUS=) once the exporter is bound and the
//                     drivers are open or marked degraded
//   SetStatus("...")  STATUS= with the current state, at any time
//   Watchdog()        WATCHDOG=1, from the loop that does the work, every
//                     WatchdogPeriod() (half of WatchdogSec) or more often
//   Reloading()       RELOADING=1 + MONOTONIC_USEC=<CLOCK_MONOTONIC us>
//                     before a SIGHUP reload; Ready() again after it
//   Stopping("...")   STOPPING=1 when the shutdown begins
//   ExtendTimeout(d)  EXTEND_TIMEOUT_USEC=: more time for the step in
//                     progress (parking a long scan after SIGTERM)
// Send errors (the socket went away) come back as values; the caller logs
// them and carries on: losing the manager is not a reason to stop recording.
// Not thread-safe for the watchdog bookkeeping; call it from the main loop.
#pragma once

#include <chrono>
#include <optional>
#include <string>

#include "core/result.h"

namespace combwatch::daemon {

class Notifier {
 public:
  using Clock = std::chrono::steady_clock;

  Notifier();
  Notifier(const Notifier&) = delete;
  Notifier& operator=(const Notifier&) = delete;

  // True when $NOTIFY_SOCKET was set at construction.
  bool enabled() const { return enabled_; }
  // The WatchdogSec the manager asked for, when the watchdog is on for this pid.
  std::optional<std::chrono::microseconds> WatchdogTimeout() const { return watchdog_timeout_; }
  // Half of WatchdogTimeout (sd_watchdog_enabled(3)'s advice); zero when off.
  std::chrono::microseconds WatchdogPeriod() const;

  Status Ready(const std::string& status = {});
  Status SetStatus(const std::string& status);
  Status Reloading();
  Status Stopping(const std::string& status = {});
  // EXTEND_TIMEOUT_USEC=<d>: the current start-up, reload or stop step
  // may take `d` longer than its TimeoutSec (resend before it runs out).
  Status ExtendTimeout(std::chrono::microseconds d);
  // WATCHDOG=1 now (no-op when the watchdog is off).
  Status Watchdog();
  // WATCHDOG=1 when at least WatchdogPeriod() passed since the last one (or
  // none was sent yet); lets the loop call it on every iteration.
  Status WatchdogIfDue(Clock::time_point now = Clock::now());

  // Sends one raw state string ("KEY=value\n..."); exposed for extensions
  // such as ERRNO= or EXTEND_TIMEOUT_USEC=.
  Status Send(const std::string& state);

 private:
  bool enabled_ = false;
  std::optional<std::chrono::microseconds> watchdog_timeout_;
  std::optional<Clock::time_point> last_watchdog_;
};

// STATUS= text must be one line: newlines become spaces.
std::string SanitizeStatus(const std::string& status);

}  // namespace combwatch::daemon
