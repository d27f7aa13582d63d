add_executable(combwatchd main.cc)
target_link_libraries(combwatchd PRIVATE combwatch_lifecycle combwatch_process combwatch_version CLI11::CLI11)
set_target_properties(combwatchd PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
install(TARGETS combwatchd RUNTIME DESTINATION bin)
