# combwatch_core: value types, scan format, image ops, registration, weights.
# Depends on OpenCV, Eigen, Ceres (the pose graph), libvips (the mosaic; through pkg-config `vips`) and
# libdeflate (the frames' PNG decoder, core/scan/png_decode.h) only.
file(GLOB_RECURSE CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(combwatch_core STATIC ${CORE_SOURCES})
target_link_libraries(combwatch_core PUBLIC ${OpenCV_LIBS} Eigen3::Eigen Ceres::ceres nlohmann_json::nlohmann_json
                      Threads::Threads PkgConfig::VIPS PkgConfig::DEFLATE nanoflann::nanoflann)
target_include_directories(combwatch_core PUBLIC ${OpenCV_INCLUDE_DIRS})
# Reductions in the KLT's accumulation loop vectorise under `omp simd` without
# pulling in the OpenMP runtime; sqrt in the image loops vectorises only when
# it need not set errno (nothing in core reads errno from maths).
target_compile_options(combwatch_core PRIVATE -fopenmp-simd -fno-math-errno)
