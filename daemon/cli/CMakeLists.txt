# The `combwatch` command line: thin subcommands over the libraries, one cmd_*.cc each.
file(GLOB CLI_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_executable(combwatch ${CLI_SOURCES})
target_link_libraries(combwatch PRIVATE combwatch_process combwatch_version combwatch_diagnostics combwatch_history combwatch_sim combwatch_bench
                      combwatch_http combwatch_slurm CLI11::CLI11)
# The map page needs the viewer beside the binary (build tree: web/openseadragon).
add_dependencies(combwatch combwatch_web)
set_target_properties(combwatch PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
install(TARGETS combwatch RUNTIME DESTINATION bin)
