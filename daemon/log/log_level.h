// The daemon's log levels, apart from the logger itself: the configuration
// (daemon.log_level) needs the names and nothing else, so that the config
// loader builds without the logger (std::source_location, which Debian 12's
// clang 14 cannot compile against libstdc++ 12; the config fuzz target is
// built with it).
#pragma once

#include <string_view>

#include "core/enum_names.h"

namespace combwatch::daemon {

// Values are the syslog priorities journald stores in PRIORITY.
enum class LogLevel { kError = 3, kWarn = 4, kInfo = 6, kDebug = 7 };

// "error", "warn" (also "warning"), "info", "debug"; false on anything else.
bool ParseLogLevel(std::string_view name, LogLevel* level);
inline constexpr EnumName<LogLevel> kLogLevelNames[] = {
    {LogLevel::kError, "error"}, {LogLevel::kWarn, "warn"}, {LogLevel::kInfo, "info"}, {LogLevel::kDebug, "debug"}};
constexpr std::span<const EnumName<LogLevel>> EnumNames(LogLevel) { return kLogLevelNames; }
inline const char* LogLevelName(LogLevel v) { return NameOf(v); }

}  // namespace combwatch::daemon
