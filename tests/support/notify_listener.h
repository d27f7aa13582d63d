// A stand-in for the service manager's end of sd_notify(3), for tests.
//
// NotifyListener binds an AF_UNIX SOCK_DGRAM socket (abstract by default,
// or a path in a fresh temporary directory), and hands the caller the value
// to put in $NOTIFY_SOCKET for the process under test. Each datagram becomes a
// NotifyMessage with its KEY=value fields, the kernel's receive time
// (SO_TIMESTAMPNS, so a test that reads late still sees the real cadence) and
// the sender's pid (SO_PASSCRED, as NotifyAccess=main checks it). Messages
// are kept in arrival order; Next / WaitFor block with a timeout. Not
// thread-safe: one test thread owns it.
//
// For a daemon started as a child: put socket_name() in its NOTIFY_SOCKET
// and, to switch its watchdog on, WATCHDOG_USEC without WATCHDOG_PID (an
// unset WATCHDOG_PID means "whoever reads it"; a set one must be the child's pid).
#pragma once

#include <sys/types.h>

#include <chrono>
#include <cstdint>
#include <map>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "core/result.h"

namespace combwatch::testing {

struct NotifyMessage {
  std::string text;                           // the datagram as sent
  std::map<std::string, std::string> fields;  // KEY=value lines (the last one wins)
  int64_t received_ns = 0;                    // CLOCK_REALTIME, kernel receive time
  pid_t sender_pid = 0;                       // 0 when no credentials came with it

  bool Has(const std::string& key, const std::string& value) const;
};

class NotifyListener {
 public:
  enum class Address { kAbstract, kPath };
  static Result<std::unique_ptr<NotifyListener>> Create(Address address = Address::kAbstract);
  ~NotifyListener();
  NotifyListener(const NotifyListener&) = delete;
  NotifyListener& operator=(const NotifyListener&) = delete;

  // The value for $NOTIFY_SOCKET: "@name" (abstract) or an absolute path.
  const std::string& socket_name() const { return socket_name_; }

  // The next message not returned by Next yet, waiting up to `timeout`.
  std::optional<NotifyMessage> Next(std::chrono::milliseconds timeout);
  // Reads until a message has KEY=value (searching those already received
  // but not yet matched by an earlier WaitFor too); nullopt on timeout.
  std::optional<NotifyMessage> WaitFor(const std::string& key, const std::string& value,
                                       std::chrono::milliseconds timeout);
  // Reads whatever is queued without waiting; returns every message so far.
  const std::vector<NotifyMessage>& Drain();
  const std::vector<NotifyMessage>& messages() const { return messages_; }

 private:
  NotifyListener() = default;
  // Receives one datagram into messages_ if one arrives within `timeout`.
  bool ReceiveOne(std::chrono::milliseconds timeout);

  int fd_ = -1;
  std::string socket_name_;
  std::string temp_dir_;  // kPath: removed with the socket in the destructor
  std::vector<NotifyMessage> messages_;
  size_t next_ = 0;        // Next's cursor
  size_t wait_cursor_ = 0;  // WaitFor's cursor
};

}  // namespace combwatch::testing
