# Benchmarks and evaluation harnesses. They are run by hand or through
# `combwatch bench`, never as timed tests.
# Real-frame evaluation data cut from ../shared (core only, so core tests use it).
add_library(combwatch_tiles STATIC static_camera_tiles.cc)
target_link_libraries(combwatch_tiles PUBLIC combwatch_core)

add_library(combwatch_bench STATIC pair_bench.cc)
target_link_libraries(combwatch_bench PUBLIC combwatch_tiles combwatch_sim)

add_executable(klt_explore klt_explore.cc)
target_link_libraries(klt_explore PRIVATE combwatch_bench)
add_subdirectory(register3d)
