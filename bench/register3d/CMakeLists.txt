# The 3D registration benchmark. PCL's ICP joins as a peer only when PCL is
# installed (scripts/setup.sh --bench); the main build never needs it.
add_executable(register3d_bench register3d_bench.cc)
target_link_libraries(register3d_bench PRIVATE combwatch_register3d_cases CLI11::CLI11)
# PCL's config looks for VTK (an optional dependency of registration's
# features -> 2d), and Debian's VTK config fails without MPI; the ICP needs
# neither, so VTK is kept out of this lookup.
set(CMAKE_DISABLE_FIND_PACKAGE_VTK TRUE)
find_package(PCL QUIET COMPONENTS common registration kdtree)
unset(CMAKE_DISABLE_FIND_PACKAGE_VTK)
if(PCL_FOUND)
  target_compile_definitions(register3d_bench PRIVATE COMBWATCH_HAVE_PCL ${PCL_DEFINITIONS})
  target_include_directories(register3d_bench SYSTEM PRIVATE ${PCL_INCLUDE_DIRS})
  target_link_libraries(register3d_bench PRIVATE ${PCL_LIBRARIES})
  message(STATUS "register3d_bench: with PCL ${PCL_VERSION} ICP")
else()
  message(STATUS "register3d_bench: PCL not found, PCL ICP column left out (scripts/setup.sh --bench)")
endif()

# Stage diagnostics on one view pair (the measurements behind docs/register3d.md).
add_executable(register3d_probe register3d_probe.cc)
target_link_libraries(register3d_probe PRIVATE combwatch_register3d_cases CLI11::CLI11)
