# combwatch_log_level: the level names alone (the configuration needs only
# these; it stays free of the logger's std::source_location, see log_level.h).
add_library(combwatch_log_level STATIC log_level.cc)
# combwatch_log: the daemon's logger (journald fields under systemd, stderr lines otherwise).
add_library(combwatch_log STATIC logger.cc)
target_link_libraries(combwatch_log PUBLIC combwatch_log_level Threads::Threads PRIVATE PkgConfig::LIBSYSTEMD)
