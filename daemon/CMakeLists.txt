# daemon/: the wiring layer. The `combwatch` CLI lives in daemon/cli (thin
# subcommands over the libraries); combwatchd joins it in the daemon issue.
add_subdirectory(http)
add_subdirectory(cli)
