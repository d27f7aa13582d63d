cmake_minimum_required(VERSION 3.22)
project(combwatch VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE RelWithDebInfo CACHE STRING "Build type" FORCE)
endif()
# Inner loops are written to auto-vectorise at the distribution's baseline ISA;
# -O3 matters for them, -march=native is deliberately not used (the binary runs
# on whatever robot PC it is installed on).
#
# Sanitizer builds (COMBWATCH_SANITIZE below) use -O1 -g1 instead, as the
# sanitizers' own documentation recommends: reports keep their lines and
# stacks, and the build (which CI makes) compiles faster than at -O3.
if(COMBWATCH_SANITIZE)
  set(CMAKE_CXX_FLAGS_RELWITHDEBINFO "-O1 -g1 -DNDEBUG")
else()
  string(APPEND CMAKE_CXX_FLAGS_RELWITHDEBINFO " -O3")
endif()
add_compile_options(-Wall -Wextra -Wno-unused-parameter)

option(COMBWATCH_BUILD_TESTS "Build the test suite" ON)

# Compiler cache: CI builds a clean clone every time (three builds: plain,
# sanitizers, fuzz), and ccache turns the unchanged translation units into
# cache hits. Paths are made relative to the source tree (CCACHE_BASEDIR) and
# the build directory is left out of the hash, so a clone at another path hits
# the same entries. Off with -DCOMBWATCH_CCACHE=OFF; absent ccache, no launcher.
option(COMBWATCH_CCACHE "Compile through ccache when it is installed" ON)
if(COMBWATCH_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  find_program(COMBWATCH_CCACHE_PROGRAM ccache)
  if(COMBWATCH_CCACHE_PROGRAM)
    set(CMAKE_CXX_COMPILER_LAUNCHER
        ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} CCACHE_NOHASHDIR=1
        CCACHE_MAXSIZE=8G ${COMBWATCH_CCACHE_PROGRAM})
  endif()
endif()

# Sanitizer builds (scripts/sanitize.sh): COMBWATCH_SANITIZE=address,undefined
# or thread adds -fsanitize=<list> to every target, compiled and linked alike.
set(COMBWATCH_SANITIZE "" CACHE STRING "Sanitizers for every target: address,undefined | thread | empty")
if(COMBWATCH_SANITIZE)
  if(COMBWATCH_SANITIZE MATCHES "thread" AND COMBWATCH_SANITIZE MATCHES "address")
    message(FATAL_ERROR "COMBWATCH_SANITIZE: thread cannot be combined with address")
  endif()
  add_compile_options(-fsanitize=${COMBWATCH_SANITIZE} -fno-omit-frame-pointer)
  add_link_options(-fsanitize=${COMBWATCH_SANITIZE})
  # Library threads get at least 1 MiB of stack (scripts/sanitizers/thread_stack.cc
  # says why): linked into every executable, exported so that shared libraries
  # bind to it.
  add_library(combwatch_sanitizer_stack STATIC scripts/sanitizers/thread_stack.cc)
  target_link_libraries(combwatch_sanitizer_stack PUBLIC ${CMAKE_DL_LIBS})
  link_libraries(combwatch_sanitizer_stack)
  add_link_options(LINKER:--undefined=pthread_attr_setstacksize
                   LINKER:--export-dynamic-symbol=pthread_attr_setstacksize)
endif()

# libFuzzer targets in tests/fuzz (scripts/fuzz.sh). They need clang: the
# fuzzer runtime is clang's, and every library is instrumented for coverage
# (-fsanitize=fuzzer-no-link) so that the parsers in core guide the fuzzer.
option(COMBWATCH_FUZZ "Build the libFuzzer targets (clang only)" OFF)
if(COMBWATCH_FUZZ)
  if(NOT CMAKE_CXX_COMPILER_ID STREQUAL "Clang")
    message(FATAL_ERROR "COMBWATCH_FUZZ=ON needs clang (cmake -DCMAKE_CXX_COMPILER=clang++-14)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link,address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(OpenCV 4 REQUIRED COMPONENTS core imgproc imgcodecs video dnn)
find_package(Eigen3 3.3 REQUIRED NO_MODULE)
find_package(Ceres REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
find_package(CLI11 CONFIG REQUIRED)
find_package(Threads REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(VIPS REQUIRED IMPORTED_TARGET vips)
pkg_check_modules(DEFLATE REQUIRED IMPORTED_TARGET libdeflate)
find_package(nanoflann REQUIRED)  # header-only k-d tree of the 3D registration's ICP

# Sources include headers by their path from the repository root: "core/affine.h".
include_directories(${CMAKE_SOURCE_DIR})

# The version string, once: project(VERSION) -> combwatch/version.h (an
# interface library, so whoever prints or exports it says so in CMake).
configure_file(${CMAKE_SOURCE_DIR}/core/version.h.in ${CMAKE_BINARY_DIR}/generated/combwatch/version.h @ONLY)
add_library(combwatch_version INTERFACE)
target_include_directories(combwatch_version INTERFACE ${CMAKE_BINARY_DIR}/generated)

# One helper registers every test: combwatch_add_test(name SOURCES a.cc LIBS lib...)
if(COMBWATCH_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  include(GoogleTest)
endif()
function(combwatch_add_test name)
  if(NOT COMBWATCH_BUILD_TESTS)
    return()
  endif()
  cmake_parse_arguments(T "" "RESOURCE_LOCK" "SOURCES;LIBS;LABELS" ${ARGN})
  add_executable(${name} ${T_SOURCES})
  target_link_libraries(${name} PRIVATE ${T_LIBS} GTest::gtest GTest::gtest_main)
  target_compile_definitions(${name} PRIVATE
    COMBWATCH_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
    COMBWATCH_BINARY_DIR="${CMAKE_BINARY_DIR}")
  # Test names start with the area ("mapping.MapJob.SmallPresetMapsBetterThanOdometry"),
  # so `ctest -R 'mapping|history'` selects areas as the labels do.
  string(REGEX REPLACE "^combwatch_(.*)_tests$" "\\1" area ${name})
  set(extra_properties)
  if(T_RESOURCE_LOCK)
    set(extra_properties RESOURCE_LOCK ${T_RESOURCE_LOCK})
  endif()
  gtest_discover_tests(${name} DISCOVERY_TIMEOUT 60 TEST_PREFIX "${area}."
                       PROPERTIES LABELS "${T_LABELS}" ${extra_properties})
endfunction()

add_subdirectory(core)
add_subdirectory(sim)
add_subdirectory(drivers)
add_subdirectory(diagnostics)
add_subdirectory(bench)
add_subdirectory(web)
add_subdirectory(daemon)
add_subdirectory(systemd)
if(COMBWATCH_BUILD_TESTS)
  add_subdirectory(tests)
endif()
if(COMBWATCH_FUZZ)
  add_subdirectory(tests/fuzz)
endif()
