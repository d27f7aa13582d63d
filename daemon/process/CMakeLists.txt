# combwatch_process: the binaries' process-wide allocator policy (memory.h);
# linked by the executables only, never by a library.
add_library(combwatch_process STATIC memory.cc)
