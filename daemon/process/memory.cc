#include "daemon/process/memory.h"

#include <malloc.h>

namespace combwatch {

void KeepLargeAllocations() {
  // Serve image buffers from the heap and do not trim it back after every free.
  mallopt(M_MMAP_THRESHOLD, 512 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, 1024 * 1024 * 1024);
  mallopt(M_TOP_PAD, 64 * 1024 * 1024);
}

void KeepLargeAllocationsBounded() {
  mallopt(M_MMAP_THRESHOLD, 64 * 1024 * 1024);
  mallopt(M_TRIM_THRESHOLD, 64 * 1024 * 1024);
  mallopt(M_TOP_PAD, 16 * 1024 * 1024);
  mallopt(M_ARENA_MAX, 4);
}

}  // namespace combwatch
