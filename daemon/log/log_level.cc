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

}  // namespace combwatch::daemon
