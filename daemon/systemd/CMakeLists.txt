# combwatch_systemd: sd_notify (READY, STATUS, WATCHDOG, RELOADING, STOPPING) for Type=notify.
file(GLOB SYSTEMD_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(combwatch_systemd STATIC ${SYSTEMD_SOURCES})
target_link_libraries(combwatch_systemd PRIVATE PkgConfig::LIBSYSTEMD)
