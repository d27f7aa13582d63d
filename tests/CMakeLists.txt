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

# Point clouds and the 3D registration. The real scans (the Stanford bunny and
# PCL's stereo table scene) come from Debian's python3-pcl examples, fetched
# once into the build tree at configure time; without them those tests skip.
set(COMBWATCH_PCL_DATA ${CMAKE_BINARY_DIR}/testdata/pcl)
if(NOT EXISTS ${COMBWATCH_PCL_DATA}/table_scene_mug_stereo_textured.pcd)
  set(_fetch ${CMAKE_BINARY_DIR}/testdata/fetch)
  file(MAKE_DIRECTORY ${_fetch} ${COMBWATCH_PCL_DATA})
  execute_process(COMMAND apt-get download python3-pcl WORKING_DIRECTORY ${_fetch}
                  RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET TIMEOUT 120)
  file(GLOB _deb ${_fetch}/python3-pcl_*.deb)
  if(_rc EQUAL 0 AND _deb)
    list(GET _deb 0 _deb)
    execute_process(COMMAND dpkg -x ${_deb} ${_fetch}/x RESULT_VARIABLE _rc OUTPUT_QUIET ERROR_QUIET)
    set(_ex ${_fetch}/x/usr/share/doc/python3-pcl/examples)
    foreach(_f official/Surface/bun0.pcd pcldata/tutorials/table_scene_mug_stereo_textured.pcd)
      if(EXISTS ${_ex}/${_f})
        file(COPY ${_ex}/${_f} DESTINATION ${COMBWATCH_PCL_DATA})
      endif()
    endforeach()
  endif()
  file(REMOVE_RECURSE ${_fetch})
  if(EXISTS ${COMBWATCH_PCL_DATA}/table_scene_mug_stereo_textured.pcd)
    message(STATUS "testdata: python3-pcl's bun0.pcd and table scene in ${COMBWATCH_PCL_DATA}")
  else()
    message(STATUS "testdata: could not fetch python3-pcl (offline?); the real-scan tests will skip")
  endif()
endif()
file(GLOB POINTCLOUD_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/pointcloud/*_test.cc)
combwatch_add_test(combwatch_pointcloud_tests SOURCES ${POINTCLOUD_TESTS} tests_common.cc
                   LIBS combwatch_register3d_cases)
