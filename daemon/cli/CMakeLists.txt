# The `combwatch` command line: thin subcommands over the libraries.
add_executable(combwatch main.cc ../process/memory.cc)
target_link_libraries(combwatch PRIVATE combwatch_diagnostics combwatch_sim combwatch_bench CLI11::CLI11)
set_target_properties(combwatch PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
install(TARGETS combwatch RUNTIME DESTINATION bin)
