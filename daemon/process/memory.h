// Process-wide allocator policy for the binaries (not the libraries: core
// keeps no global state).
//
// Registration allocates and frees image-sized buffers (8 MB per 1920x1080
// float plane) for every frame. glibc serves blocks that large with mmap and
// returns them on free, so each new frame pays first-touch page faults on
// every page: on the gantry PC's VM-like kernels that made preprocessing a
// 1920x1080 frame 250-340 ms instead of 26-41 ms (measured with the same
// binary, /tmp/prof in the issue note). Keeping freed blocks in the heap
// fixes it; the working set is bounded by the diagnosis's sliding window, so
// the resident size stays at its peak instead of growing.
#pragma once

namespace combwatch {

void KeepLargeAllocations();

// The daemon's variant: the same reuse of image-sized blocks, but with at
// most four malloc arenas and the heap trimmed beyond 64 MB of free space.
// combwatchd runs a dozen threads for months; with one arena per thread and
// no trimming each arena kept its own peak (518 MB resident on a 1920x1080
// replay, flat over the scan) against a 500 MB budget.
void KeepLargeAllocationsBounded();

}  // namespace combwatch
