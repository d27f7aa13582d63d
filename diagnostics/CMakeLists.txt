# combwatch_diagnostics: pair scheduling, per-scan summary, evaluation against
# truth, health rules. Depends on core only.
# metrics/ (prometheus-cpp) and history/ (SQLite) are libraries of their own,
# so nothing that only diagnoses links an HTTP server or a database.
file(GLOB_RECURSE DIAG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER DIAG_SOURCES EXCLUDE REGEX "/diagnostics/(metrics|history)/")
if(NOT DIAG_SOURCES)
  return()
endif()
add_library(combwatch_diagnostics STATIC ${DIAG_SOURCES})
target_link_libraries(combwatch_diagnostics PUBLIC combwatch_core)

# combwatch_metrics: the Prometheus exporter: prometheus-cpp's registry and
# text format, served by civetweb (the server of prometheus-cpp's pull
# exposer) with one request router (metrics.cc) for /metrics and the pages
# beside it.
file(GLOB METRICS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/metrics/*.cc)
if(METRICS_SOURCES)
  find_package(prometheus-cpp CONFIG REQUIRED)
  find_package(civetweb CONFIG REQUIRED)
  add_library(combwatch_metrics STATIC ${METRICS_SOURCES})
  target_link_libraries(combwatch_metrics PUBLIC combwatch_diagnostics combwatch_version
                        PRIVATE prometheus-cpp::core civetweb::civetweb-cpp civetweb::civetweb)
endif()

# combwatch_history: the SQLite history and mapping job queue.
file(GLOB HISTORY_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/history/*.cc)
if(HISTORY_SOURCES)
  find_package(SQLite3 REQUIRED)
  add_library(combwatch_history STATIC ${HISTORY_SOURCES})
  target_link_libraries(combwatch_history PUBLIC combwatch_diagnostics PRIVATE SQLite::SQLite3)
endif()
