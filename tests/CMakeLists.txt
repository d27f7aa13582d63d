# One test executable per area; each *_test.cc in the area's folder joins it.
file(GLOB CORE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*_test.cc)
combwatch_add_test(combwatch_core_tests SOURCES ${CORE_TESTS} tests_common.cc LIBS combwatch_core combwatch_tiles)

file(GLOB SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cc)
if(SIM_TESTS)
  combwatch_add_test(combwatch_sim_tests SOURCES ${SIM_TESTS} tests_common.cc LIBS combwatch_sim)
endif()

file(GLOB DRIVER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/drivers/*_test.cc)
if(DRIVER_TESTS)
  combwatch_add_test(combwatch_drivers_tests SOURCES ${DRIVER_TESTS} tests_common.cc
                     LIBS combwatch_drivers PkgConfig::ARAVIS PkgConfig::GPIODCXX)
endif()

file(GLOB DIAG_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/diagnostics/*_test.cc)
if(DIAG_TESTS)
  combwatch_add_test(combwatch_diagnostics_tests SOURCES ${DIAG_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_sim)
endif()

file(GLOB E2E_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/e2e/*_test.cc)
if(E2E_TESTS)
  combwatch_add_test(combwatch_e2e_tests SOURCES ${E2E_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_sim combwatch_tiles LABELS e2e)
endif()
if(E2E_TESTS)
  add_dependencies(combwatch_e2e_tests combwatch)  # the CLI tests run the binary
endif()

# Test support shared by the daemon-side areas (the NOTIFY_SOCKET stand-in).
add_library(combwatch_test_support STATIC support/notify_listener.cc)

file(GLOB DAEMON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/daemon/*_test.cc)
if(DAEMON_TESTS)
  combwatch_add_test(combwatch_daemon_tests SOURCES ${DAEMON_TESTS} tests_common.cc
                     LIBS combwatch_config combwatch_log combwatch_systemd combwatch_test_support)
endif()

# tests/systemd: logger and sd_notify. Kept apart from the OpenCV-linked
# areas so each of its many small test processes starts in milliseconds.
file(GLOB SYSTEMD_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/systemd/*_test.cc)
if(SYSTEMD_TESTS)
  combwatch_add_test(combwatch_systemd_tests SOURCES ${SYSTEMD_TESTS} tests_common.cc
                     LIBS combwatch_log combwatch_systemd combwatch_test_support)
endif()

# tests/system: the CI checks of what gets installed on a robot PC (the unit
# passes systemd-analyze verify and scores <= 2.5 in systemd-analyze security,
# cmake --install puts every file in place).
file(GLOB SYSTEM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/system/*_test.cc)
if(SYSTEM_TESTS)
  combwatch_add_test(combwatch_system_tests SOURCES ${SYSTEM_TESTS} tests_common.cc
                     LIBS combwatch_config LABELS system)
  include(GNUInstallDirs)
  target_compile_definitions(combwatch_system_tests PRIVATE
    COMBWATCH_CMAKE_COMMAND="${CMAKE_COMMAND}"
    COMBWATCH_INSTALL_FULL_BINDIR="${CMAKE_INSTALL_FULL_BINDIR}"
    COMBWATCH_CONFIG_DIR="${COMBWATCH_CONFIG_DIR}")
endif()
