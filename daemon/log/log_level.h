// The daemon's log levels, apart from the logger itself: the configuration
// (daemon.log_level) needs the names and nothing else, so that the config
// loader builds without the logger (std::source_location, which Debian 12's
// clang 14 cannot compile against libstdc++ 12; the config fuzz target is
// built with it).
#pragma once

#include <string_view>

namespace combwatch::daemon {

// Values are the syslog priorities journald stores in PRIORITY.
enum class LogLevel { kError = 3, kWarn = 4, kInfo = 6, kDebug = 7 };

// "error", "warn" (also "warning"), "info", "debug"; false on anything else.
bool ParseLogLevel(std::string_view name, LogLevel* level);
const char* LogLevelName(LogLevel level);

}  // namespace combwatch::daemon
