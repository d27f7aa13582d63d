# combwatch_log: the daemon's logger (journald fields under systemd, stderr lines otherwise).
file(GLOB LOG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(combwatch_log STATIC ${LOG_SOURCES})
target_link_libraries(combwatch_log PUBLIC Threads::Threads PRIVATE PkgConfig::LIBSYSTEMD)
