// Sanitizer builds only (COMBWATCH_SANITIZE): a floor of 1 MiB on thread
// stack sizes that a library asks for.
//
// Debian's civetweb (under prometheus-cpp's Exposer and our HTTP server) is
// compiled with USE_STACK_SIZE=102400 and starts its workers with 100 KiB
// stacks. That is enough in a normal build, but under AddressSanitizer every
// metrics request overflowed it (stack-overflow in vsnprintf below mg_printf,
// the worker's whole stack 14 frames deep), so the exporter tests failed on a
// sanitizer artefact rather than on a finding. Linked into every executable of
// a sanitizer build, this definition interposes libc's for all libraries;
// normal builds do not contain it.
#include <dlfcn.h>
#include <pthread.h>

#include <cstddef>

extern "C" int pthread_attr_setstacksize(pthread_attr_t* attr, size_t size) {
  using Fn = int (*)(pthread_attr_t*, size_t);
  static const Fn real = reinterpret_cast<Fn>(dlsym(RTLD_NEXT, "pthread_attr_setstacksize"));
  constexpr size_t kFloor = size_t(1) << 20;
  return real(attr, size < kFloor ? kFloor : size);
}
