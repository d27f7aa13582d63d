# One test executable per area; each *_test.cc in the area's folder joins it.
file(GLOB CORE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*_test.cc)
combwatch_add_test(combwatch_core_tests SOURCES ${CORE_TESTS} tests_common.cc LIBS combwatch_core combwatch_tiles combwatch_sim)

file(GLOB SIM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/sim/*_test.cc)
if(SIM_TESTS)
  combwatch_add_test(combwatch_sim_tests SOURCES ${SIM_TESTS} tests_common.cc LIBS combwatch_sim)
endif()

file(GLOB DRIVER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/drivers/*_test.cc)
if(DRIVER_TESTS)
  combwatch_add_test(combwatch_drivers_tests SOURCES ${DRIVER_TESTS} tests_common.cc
                     LIBS combwatch_drivers combwatch_test_support PkgConfig::ARAVIS PkgConfig::GPIODCXX)
endif()

file(GLOB DIAG_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/diagnostics/*_test.cc)
if(DIAG_TESTS)
  combwatch_add_test(combwatch_diagnostics_tests SOURCES ${DIAG_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_sim LABELS diagnostics)
endif()

file(GLOB E2E_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/e2e/*_test.cc)
if(E2E_TESTS)
  combwatch_add_test(combwatch_e2e_tests SOURCES ${E2E_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_sim combwatch_tiles LABELS e2e)
endif()
if(E2E_TESTS)
  add_dependencies(combwatch_e2e_tests combwatch)  # the CLI tests run the binary
endif()

# Test support shared by the daemon-side areas: the NOTIFY_SOCKET stand-in, a
# loopback HTTP client, a real Prometheus server run for the duration of a
# test, child processes.
file(GLOB SUPPORT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/support/*.cc)
if(SUPPORT_SOURCES AND COMBWATCH_BUILD_TESTS)
  add_library(combwatch_test_support STATIC ${SUPPORT_SOURCES})
  target_link_libraries(combwatch_test_support PUBLIC combwatch_core combwatch_http nlohmann_json::nlohmann_json)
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

# The regression scans (tests/regression/README.md): diagnose and map outputs
# against the checked-in expectations, one test per case; the BeesBook cases
# skip (77) without ../shared.
find_package(Python3 REQUIRED COMPONENTS Interpreter)
foreach(case sim-can damaged beesbook-2016 beesbook-2015)
  add_test(NAME regression.${case}
           COMMAND ${Python3_EXECUTABLE} ${CMAKE_CURRENT_SOURCE_DIR}/regression/regress.py
                   --combwatch $<TARGET_FILE:combwatch> --case ${case})
  set_tests_properties(regression.${case} PROPERTIES SKIP_RETURN_CODE 77 LABELS regression)
endforeach()

file(GLOB HISTORY_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/history/*_test.cc)
if(HISTORY_TESTS)
  find_package(SQLite3 REQUIRED)  # the tests build odd files with SQLite directly
  combwatch_add_test(combwatch_history_tests SOURCES ${HISTORY_TESTS} tests_common.cc
                     LIBS combwatch_history SQLite::SQLite3)
  add_dependencies(combwatch_history_tests combwatch)  # history_cli_test runs the binary
endif()


file(GLOB DAEMON_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/daemon/*_test.cc)
if(DAEMON_TESTS)
  combwatch_add_test(combwatch_daemon_tests SOURCES ${DAEMON_TESTS} tests_common.cc
                     LIBS combwatch_config combwatch_log combwatch_systemd combwatch_lifecycle combwatch_test_support
                     LABELS daemon)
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

# tests/combwatchd: the daemon end to end (replayed scans, Prometheus, sd_notify, faults, kills).
file(GLOB COMBWATCHD_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/combwatchd/*_test.cc)
if(COMBWATCHD_TESTS)
  find_package(SQLite3 REQUIRED)
  # Whole daemons at real pace (faults, kills, soak, a real Prometheus): one at
  # a time (RESOURCE_LOCK combwatchd_daemons), so `ctest -j` never runs two
  # against each other; the light tests still run beside them.
  combwatch_add_test(combwatch_combwatchd_tests SOURCES ${COMBWATCHD_TESTS} combwatchd/daemon_support.cc tests_common.cc
                     LIBS combwatch_history combwatch_test_support SQLite::SQLite3 LABELS e2e
                     RESOURCE_LOCK combwatchd_daemons)
  add_dependencies(combwatch_combwatchd_tests combwatchd combwatch)
endif()

file(GLOB MAPPING_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mapping/*_test.cc)
if(MAPPING_TESTS)
  combwatch_add_test(combwatch_mapping_tests SOURCES ${MAPPING_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_sim combwatch_bench_graph LABELS mapping)
endif()

# The Slurm backend of the mapping job on a real single-node cluster (munged,
# slurmctld, slurmd started by each test in a temp folder; skipped when not installed).
file(GLOB SLURM_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/slurm/*_test.cc)
if(SLURM_TESTS)
  combwatch_add_test(combwatch_slurm_tests SOURCES ${SLURM_TESTS} tests_common.cc
                     LIBS combwatch_slurm combwatch_sim combwatch_history combwatch_test_support LABELS slurm)
  add_dependencies(combwatch_slurm_tests combwatch combwatchd)  # the tests run the binaries
endif()

# The mosaic: renderer and files (core), and the page in headless Chromium
# against the combwatch binary and the static server.
file(GLOB MOSAIC_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/mosaic/*_test.cc)
if(MOSAIC_TESTS)
  combwatch_add_test(combwatch_mosaic_tests SOURCES ${MOSAIC_TESTS} tests_common.cc
                     LIBS combwatch_core combwatch_http combwatch_test_support)
  add_dependencies(combwatch_mosaic_tests combwatch)  # the page test runs the binary (and its viewer)
endif()

# tests/report: the scan report's fits, and its page in headless Chromium.
file(GLOB REPORT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/report/*_test.cc)
if(REPORT_TESTS)
  combwatch_add_test(combwatch_report_tests SOURCES ${REPORT_TESTS} tests_common.cc
                     LIBS combwatch_diagnostics combwatch_history combwatch_sim combwatch_http combwatch_test_support)
  add_dependencies(combwatch_report_tests combwatch)  # the page test runs the binary (and its uPlot)
endif()

file(GLOB HTTP_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/http/*_test.cc)
if(HTTP_TESTS)
  combwatch_add_test(combwatch_http_tests SOURCES ${HTTP_TESTS} tests_common.cc LIBS combwatch_http)
endif()

# The fuzz targets' committed corpus (tests/fuzz/corpus/<name>, crash inputs
# included) replayed through each target in every build; the fuzzing itself
# is COMBWATCH_FUZZ=ON with clang (scripts/fuzz.sh).
if(NOT COMBWATCH_FUZZ)
  file(GLOB FUZZ_TARGETS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/fuzz_*.cc)
  add_library(combwatch_fuzz_replay OBJECT fuzz/harness.cc fuzz/replay_main.cc)
  foreach(source ${FUZZ_TARGETS})
    get_filename_component(name ${source} NAME_WE)
    string(REGEX REPLACE "^fuzz_" "" corpus ${name})
    add_executable(replay_${corpus} ${source} $<TARGET_OBJECTS:combwatch_fuzz_replay>)
    target_link_libraries(replay_${corpus} PRIVATE combwatch_core)
    if(corpus STREQUAL "config")
      target_link_libraries(replay_${corpus} PRIVATE combwatch_config)
    endif()
    add_test(NAME fuzz_corpus.${corpus}
             COMMAND replay_${corpus} ${CMAKE_CURRENT_SOURCE_DIR}/fuzz/corpus/${corpus})
    set_tests_properties(fuzz_corpus.${corpus} PROPERTIES LABELS fuzz_corpus)
  endforeach()
endif()

# Point clouds and the 3D registration. The real scans (the Stanford bunny,
# PCL's stereo table scene, and for the corpus of register3d_bench the LMS400
# laser table scene and a Kinect tabletop) come from Debian's python3-pcl
# examples, fetched once into the build tree at configure time; without them
# those tests skip.
set(COMBWATCH_PCL_DATA ${CMAKE_BINARY_DIR}/testdata/pcl)
if(NOT EXISTS ${COMBWATCH_PCL_DATA}/milk_cartoon_all_small_clorox.pcd)
  set(_fetch ${CMAKE_BINARY_DIR}/testdata/fetch)
  file(MAKE_DIRECTORY ${_fetch} ${COMBWATCH_PCL_DATA})
  execute_process(COMMAND apt-get download python3-pcl WORKING_DIRECTORY ${_fetch}
                  RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET TIMEOUT 120)
  file(GLOB _deb ${_fetch}/python3-pcl_*.deb)
  if(_rc EQUAL 0 AND _deb)
    list(GET _deb 0 _deb)
    execute_process(COMMAND dpkg -x ${_deb} ${_fetch}/x RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET)
    set(_ex ${_fetch}/x/usr/share/doc/python3-pcl/examples)
    foreach(_f official/Surface/bun0.pcd pcldata/tutorials/table_scene_mug_stereo_textured.pcd
               pcldata/tutorials/table_scene_lms400.pcd
               pcldata/tutorials/correspondence_grouping/milk_cartoon_all_small_clorox.pcd)
      if(EXISTS ${_ex}/${_f})
        file(COPY ${_ex}/${_f} DESTINATION ${COMBWATCH_PCL_DATA})
      endif()
    endforeach()
  endif()
  file(REMOVE_RECURSE ${_fetch})
  if(EXISTS ${COMBWATCH_PCL_DATA}/milk_cartoon_all_small_clorox.pcd)
    message(STATUS "testdata: python3-pcl's bun0.pcd and table scenes in ${COMBWATCH_PCL_DATA}")
  else()
    message(STATUS "testdata: could not fetch python3-pcl (offline?); the real-scan tests will skip")
  endif()
endif()
file(GLOB POINTCLOUD_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pointcloud/*_test.cc)
combwatch_add_test(combwatch_pointcloud_tests SOURCES ${POINTCLOUD_TESTS} tests_common.cc
                   LIBS combwatch_register3d_cases)
add_dependencies(combwatch_pointcloud_tests combwatch)  # the verdict test runs `combwatch register3d`
