# combwatch_sim: synthetic comb, bees and gantry; writes the scan format.
file(GLOB SIM_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
if(NOT SIM_SOURCES)
  return()
endif()
add_library(combwatch_sim STATIC ${SIM_SOURCES})
target_link_libraries(combwatch_sim PUBLIC combwatch_core)

# sim/fixtures: what tests, benchmarks and `combwatch bench` share (so no
# shipped binary and no test includes bench/): static-camera tiles cut from
# real frames, the KLT-against-ECC pair benchmark, synthetic pose graphs
# with truth, and the 3D registration cases cut from real scans.
add_library(combwatch_tiles STATIC fixtures/static_camera_tiles.cc)
target_link_libraries(combwatch_tiles PUBLIC combwatch_core)
add_library(combwatch_bench STATIC fixtures/pair_bench.cc)
target_link_libraries(combwatch_bench PUBLIC combwatch_tiles combwatch_sim)
add_library(combwatch_bench_graph STATIC fixtures/synthetic_graph.cc)
target_link_libraries(combwatch_bench_graph PUBLIC combwatch_core)
add_library(combwatch_register3d_cases STATIC fixtures/register3d_views.cc fixtures/register3d_corpus.cc)
target_link_libraries(combwatch_register3d_cases PUBLIC combwatch_core)
