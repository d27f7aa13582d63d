# Benchmarks and evaluation harnesses. They are run by hand or through
# `combwatch bench`, never as timed tests.
add_library(combwatch_bench STATIC beesbook_pairs.cc)
target_link_libraries(combwatch_bench PUBLIC combwatch_core)

add_executable(klt_explore klt_explore.cc)
target_link_libraries(klt_explore PRIVATE combwatch_bench)
