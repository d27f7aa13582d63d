#include "daemon/log/log_level.h"

namespace combwatch::daemon {

bool ParseLogLevel(std::string_view name, LogLevel* level) {
  if (name == "error") *level = LogLevel::kError;
  else if (name == "warn" || name == "warning") *level = LogLevel::kWarn;
  else if (name == "info") *level = LogLevel::kInfo;
  else if (name == "debug") *level = LogLevel::kDebug;
  else return false;
  return true;
}

const char* LogLevelName(LogLevel level) {
  switch (level) {
    case LogLevel::kError: return "error";
    case LogLevel::kWarn: return "warn";
    case LogLevel::kInfo: return "info";
    case LogLevel::kDebug: return "debug";
  }
  return "info";
}

}  // namespace combwatch::daemon
