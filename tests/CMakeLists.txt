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

# The mosaic: renderer and files (core), and the page in headless Chromium
# against the combwatch binary and the static server.
file(GLOB MOSAIC_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mosaic/*_test.cc)
if(MOSAIC_TESTS)
  combwatch_add_test(combwatch_mosaic_tests SOURCES ${MOSAIC_TESTS} tests_common.cc
                     LIBS combwatch_core combwatch_http)
  add_dependencies(combwatch_mosaic_tests combwatch)  # the page test runs the binary (and its viewer)
endif()

file(GLOB HTTP_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/http/*_test.cc)
if(HTTP_TESTS)
  combwatch_add_test(combwatch_http_tests SOURCES ${HTTP_TESTS} tests_common.cc LIBS combwatch_http)
endif()
