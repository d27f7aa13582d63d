# combwatch_http: the static file server behind `combwatch serve` (POSIX sockets only).
add_library(combwatch_http STATIC static_server.cc)
target_link_libraries(combwatch_http PUBLIC Threads::Threads)
