# One test executable per area; each *_test.cc in the area's folder joins it.
file(GLOB CORE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*_test.cc)
combwatch_add_test(combwatch_core_tests SOURCES ${CORE_TESTS} tests_common.cc LIBS combwatch_core combwatch_tiles)

file(GLOB SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cc)
if(SIM_TESTS)
  combwatch_add_test(combwatch_sim_tests SOURCES ${SIM_TESTS} tests_common.cc LIBS combwatch_sim)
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

# Test support shared with the daemon's end-to-end tests: a loopback HTTP
# client and a real Prometheus server run for the duration of a test.
file(GLOB SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cc)
if(SUPPORT_SOURCES AND COMBWATCH_BUILD_TESTS)
  add_library(combwatch_test_support STATIC ${SUPPORT_SOURCES})
  target_link_libraries(combwatch_test_support PUBLIC combwatch_core nlohmann_json::nlohmann_json)
endif()

file(GLOB METRICS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/metrics/*_test.cc)
if(METRICS_TESTS)
  combwatch_add_test(combwatch_metrics_tests SOURCES ${METRICS_TESTS} tests_common.cc
                     LIBS combwatch_metrics combwatch_test_support combwatch_sim)
endif()
# The alert rules: promtool check rules + promtool test rules over
# tests/metrics/*.test.yml (exit 77 = skipped when promtool is absent).
add_test(NAME metrics.alert_rules
         COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/metrics/check_rules.sh ${CMAKE_SOURCE_DIR})
set_tests_properties(metrics.alert_rules PROPERTIES SKIP_RETURN_CODE 77)

file(GLOB HISTORY_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/history/*_test.cc)
if(HISTORY_TESTS)
  find_package(SQLite3 REQUIRED)  # the tests build odd files with SQLite directly
  combwatch_add_test(combwatch_history_tests SOURCES ${HISTORY_TESTS} tests_common.cc
                     LIBS combwatch_history SQLite::SQLite3)
  add_dependencies(combwatch_history_tests combwatch)  # history_cli_test runs the binary
endif()
