# combwatch_sim: synthetic comb, bees and gantry; writes the scan format.
file(GLOB_RECURSE SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(NOT SIM_SOURCES)
  return()
endif()
add_library(combwatch_sim STATIC ${SIM_SOURCES})
target_link_libraries(combwatch_sim PUBLIC combwatch_core)
