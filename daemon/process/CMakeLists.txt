# combwatch_process: the binaries' process-wide allocator policy (memory.h)
# and where their installed web libraries are (web_library.h); linked by the
# executables only, never by a library.
add_library(combwatch_process STATIC memory.cc web_library.cc)
target_link_libraries(combwatch_process PUBLIC combwatch_core)
