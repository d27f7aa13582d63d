# combwatch_drivers: the acquisition drivers behind drivers/sources.h.
# Each device library is confined to its folder's own static library:
#   aravis/ -> aravis-0.8, gpio/ -> libgpiodcxx; socketcan/, v4l2/ and
#   replay/ need only the kernel headers and combwatch_core.
find_package(PkgConfig REQUIRED)
pkg_check_modules(ARAVIS REQUIRED IMPORTED_TARGET GLOBAL aravis-0.8)
pkg_check_modules(GPIODCXX REQUIRED IMPORTED_TARGET GLOBAL libgpiodcxx)

file(GLOB ARAVIS_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/aravis/*.cc)
if(ARAVIS_SOURCES)
  add_library(combwatch_driver_aravis STATIC ${ARAVIS_SOURCES})
  target_link_libraries(combwatch_driver_aravis PUBLIC combwatch_core PRIVATE PkgConfig::ARAVIS)
endif()

file(GLOB GPIO_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/gpio/*.cc)
if(GPIO_SOURCES)
  add_library(combwatch_driver_gpio STATIC ${GPIO_SOURCES})
  target_link_libraries(combwatch_driver_gpio PUBLIC combwatch_core PRIVATE PkgConfig::GPIODCXX)
endif()

file(GLOB DRIVER_SOURCES CONFIGURE_DEPENDS
     ${CMAKE_CURRENT_SOURCE_DIR}/replay/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/socketcan/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/v4l2/*.cc
     ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(combwatch_drivers STATIC ${DRIVER_SOURCES})
target_link_libraries(combwatch_drivers PUBLIC combwatch_core)
foreach(sub aravis gpio)
  if(TARGET combwatch_driver_${sub})
    target_link_libraries(combwatch_drivers PUBLIC combwatch_driver_${sub})
  endif()
endforeach()
