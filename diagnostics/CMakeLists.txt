# combwatch_diagnostics: pair scheduling, per-scan summary, evaluation against truth.
file(GLOB_RECURSE DIAG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(NOT DIAG_SOURCES)
  return()
endif()
add_library(combwatch_diagnostics STATIC ${DIAG_SOURCES})
target_link_libraries(combwatch_diagnostics PUBLIC combwatch_core)
