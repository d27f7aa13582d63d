# daemon/: the wiring layer. The `combwatch` CLI lives in daemon/cli (thin
# subcommands over the libraries); daemon/combwatchd the daemon, daemon/lifecycle
# its scan lifecycle.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBSYSTEMD REQUIRED IMPORTED_TARGET libsystemd)

add_subdirectory(process)
add_subdirectory(log)
add_subdirectory(systemd)
add_subdirectory(config)
add_subdirectory(http)
add_subdirectory(slurm)
add_subdirectory(cli)
add_subdirectory(lifecycle)
add_subdirectory(combwatchd)
