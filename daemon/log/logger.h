// The daemon's logger: one line per event, to the journal with structured
// fields when stderr is connected to it, as plain stderr lines otherwise.
//
// Sink selection: systemd sets $JOURNAL_STREAM to "<device>:<inode>" of the
// stream it connected to stderr. When that matches fstat(2) of fd 2 (and
// journald's socket exists: sd_journal_sendv drops events silently without
// it, so a journal sink is never used there), the logger sends each event with sd_journal_sendv: MESSAGE, PRIORITY (syslog
// level), SYSLOG_IDENTIFIER, COMPONENT, SCAN_ID (when given), CODE_FILE,
// CODE_LINE, CODE_FUNC and any extra fields (names upper-cased, characters
// outside [A-Z0-9_] replaced by '_', as journald requires). Otherwise (a
// terminal, a pipe, a test, StandardError=file:) each event is one line:
//   2026-12-13T19:40:00.123Z warn camera: frame timeout (scan_id=s1 device=cam0)
// If a journal send fails, that event goes to stderr instead, prefixed with
// "<priority>" so journald still files it at its level: nothing is lost.
//
// The level is an atomic and may change at any time (--log-level, SIGHUP
// reload); Log and SetLevel may be called from any thread, lines never
// interleave. The logger belongs to the daemon layer: core and diagnostics
// never log (they return errors as values).
#pragma once

#include <atomic>
#include <functional>
#include <mutex>
#include <source_location>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "daemon/log/log_level.h"

namespace combwatch::daemon {

// LogLevel, ParseLogLevel and LogLevelName: daemon/log/log_level.h.

enum class LogSink { kStderr, kJournal };

// True when `journal_stream` (the value of $JOURNAL_STREAM, may be null)
// names the device and inode of `fd`. Exposed for tests.
bool FdIsJournalStream(const char* journal_stream, int fd);
// The decision itself: kJournal when `fd` is the journal stream and
// journald's socket is there. Exposed for tests.
LogSink ChooseLogSink(const char* journal_stream, int fd, bool journal_listening);
// ChooseLogSink for fd 2, $JOURNAL_STREAM and /run/systemd/journal/socket.
LogSink DetectLogSink();

// One extra structured field: {"DEVICE", "cam0"}.
using LogField = std::pair<std::string, std::string>;

struct LoggerOptions {
  LogLevel level = LogLevel::kInfo;
  bool detect_sink = true;             // false: use `sink` as given
  LogSink sink = LogSink::kStderr;
  std::string identifier = "combwatchd";  // SYSLOG_IDENTIFIER
  int stderr_fd = 2;                   // where plain lines go
  // Replaces sd_journal_sendv (tests): gets the "NAME=value" fields of one
  // event, returns 0 or a negative errno like sd_journal_sendv.
  std::function<int(const std::vector<std::string>& fields)> journal_writer;

  bool IsValid(std::string* error) const;
};

class Logger {
 public:
  explicit Logger(LoggerOptions options = {});
  Logger(const Logger&) = delete;
  Logger& operator=(const Logger&) = delete;

  void SetLevel(LogLevel level) { level_.store(level, std::memory_order_relaxed); }
  LogLevel level() const { return level_.load(std::memory_order_relaxed); }
  bool Enabled(LogLevel level) const { return static_cast<int>(level) <= static_cast<int>(this->level()); }
  LogSink sink() const { return sink_; }

  // Logs one event if `level` is enabled. `component` is the part of the
  // daemon speaking ("camera", "can", "scan", "metrics", ...); `scan_id` may
  // be empty. `where` defaults to the caller's location (CODE_FILE/LINE/FUNC).
  void Log(LogLevel level, std::string_view component, std::string_view message, std::string_view scan_id = {},
           const std::vector<LogField>& fields = {},
           const std::source_location& where = std::source_location::current());

  void Error(std::string_view component, std::string_view message, std::string_view scan_id = {},
             const std::vector<LogField>& fields = {},
             const std::source_location& where = std::source_location::current()) {
    Log(LogLevel::kError, component, message, scan_id, fields, where);
  }
  void Warn(std::string_view component, std::string_view message, std::string_view scan_id = {},
            const std::vector<LogField>& fields = {},
            const std::source_location& where = std::source_location::current()) {
    Log(LogLevel::kWarn, component, message, scan_id, fields, where);
  }
  void Info(std::string_view component, std::string_view message, std::string_view scan_id = {},
            const std::vector<LogField>& fields = {},
            const std::source_location& where = std::source_location::current()) {
    Log(LogLevel::kInfo, component, message, scan_id, fields, where);
  }
  void Debug(std::string_view component, std::string_view message, std::string_view scan_id = {},
             const std::vector<LogField>& fields = {},
             const std::source_location& where = std::source_location::current()) {
    Log(LogLevel::kDebug, component, message, scan_id, fields, where);
  }

  // The journal fields of one event, in send order (exposed for tests).
  std::vector<std::string> JournalFields(LogLevel level, std::string_view component, std::string_view message,
                                         std::string_view scan_id, const std::vector<LogField>& fields,
                                         const std::source_location& where) const;
  // The stderr line of one event without the trailing newline; `time_ns` is
  // CLOCK_REALTIME (exposed for tests).
  static std::string StderrLine(int64_t time_ns, LogLevel level, std::string_view component, std::string_view message,
                                std::string_view scan_id, const std::vector<LogField>& fields);

 private:
  void WriteStderr(const std::string& line);

  LoggerOptions options_;
  LogSink sink_;
  std::atomic<LogLevel> level_;
  std::mutex write_mutex_;
};

}  // namespace combwatch::daemon
