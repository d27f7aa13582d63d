# Benchmarks and evaluation harnesses. They are run by hand or through
# `combwatch bench`, never as timed tests.
# The fixtures they share with the tests and `combwatch bench` (static-camera
# tiles, the pair benchmark, synthetic graphs, 3D cases) are in sim/fixtures.

add_executable(klt_explore klt_explore.cc)
target_link_libraries(klt_explore PRIVATE combwatch_bench)

# The replay driver's own throughput and memory (docs/drivers.md).
add_executable(replay_bench replay_bench.cc)
target_link_libraries(replay_bench PRIVATE combwatch_drivers)

# Bee-colony recovery of inter-row pairs against the plain KLT (docs/abc.md).
add_subdirectory(abc_recovery)

# The pose-graph scaling benchmark (bench/mapping): synthetic graphs with truth.
# The allocator policy of the combwatch binary, whose map command runs this solve.
add_executable(graph_bench mapping/graph_bench.cc)
target_link_libraries(graph_bench PRIVATE combwatch_bench_graph combwatch_process)

# 3D scant-overlap registration against PCL (optional peer; docs/register3d.md).
add_subdirectory(register3d)

# The clear-comb figures of a flat mosaic layer: bee share, PSNR, seam visibility (docs/mosaic.md).
add_executable(mosaic_metrics mosaic_metrics.cc)
target_link_libraries(mosaic_metrics PRIVATE combwatch_core)

# Frame decode (libpng, libspng when present), PNG level and PrepareFrame, one thread (docs/mapping.md).
add_executable(prepare_bench prepare_bench.cc)
target_link_libraries(prepare_bench PRIVATE combwatch_core combwatch_process)
find_path(COMBWATCH_SPNG_INCLUDE spng.h)
find_library(COMBWATCH_SPNG_LIBRARY spng)
if(COMBWATCH_SPNG_INCLUDE AND COMBWATCH_SPNG_LIBRARY)
  target_compile_definitions(prepare_bench PRIVATE COMBWATCH_HAVE_SPNG)
  target_link_libraries(prepare_bench PRIVATE ${COMBWATCH_SPNG_LIBRARY})
endif()
