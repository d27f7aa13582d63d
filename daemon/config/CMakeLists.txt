# combwatch_config: DaemonConfig from TOML (toml++), validated with keyed, located errors.
find_package(tomlplusplus CONFIG REQUIRED)
file(GLOB CONFIG_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
add_library(combwatch_config STATIC ${CONFIG_SOURCES})
target_link_libraries(combwatch_config PUBLIC combwatch_diagnostics combwatch_log_level combwatch_drivers
                      PRIVATE tomlplusplus::tomlplusplus)
