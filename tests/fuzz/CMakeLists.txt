# libFuzzer targets (COMBWATCH_FUZZ=ON, clang only; scripts/fuzz.sh drives them).
# Each fuzz_<name>.cc is one target `fuzz_<name>` with its seed corpus in
# corpus/<name>/. The targets link core (the parsers of untrusted recorded
# files live there); fuzz_config links the daemon config library as well
# (which needs only daemon/log/log_level.h, not the logger and its
# std::source_location, so it builds with Debian 12's clang 14 too).
file(GLOB FUZZ_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fuzz_*.cc)
add_library(combwatch_fuzz_harness OBJECT harness.cc)
foreach(source ${FUZZ_SOURCES})
  get_filename_component(target ${source} NAME_WE)
  add_executable(${target} ${source} $<TARGET_OBJECTS:combwatch_fuzz_harness>)
  target_compile_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_options(${target} PRIVATE -fsanitize=fuzzer)
  target_link_libraries(${target} PRIVATE combwatch_core)
  if(target STREQUAL "fuzz_config")
    target_link_libraries(${target} PRIVATE combwatch_config)  # the daemon's TOML loader
  endif()
  set_target_properties(${target} PROPERTIES RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/fuzz)
endforeach()
