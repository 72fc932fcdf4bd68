// The allocation counter of realtime.hpp: malloc, calloc, realloc and free defined in the
// executable, forwarding to glibc's __libc_* entry points, so that every heap allocation
// of the process (operator new included: libstdc++ calls malloc) passes here.  A
// thread-local flag and counter: one increment per call, only in a thread that asked.
// Not counted: posix_memalign, aligned_alloc and memalign (over-aligned operator new);
// nothing in the servo loop uses them (Eigen's fixed-size types live on the stack).
#include "realtime.hpp"

#include <cstddef>

extern "C" {
void *__libc_malloc(size_t);
void *__libc_calloc(size_t, size_t);
void *__libc_realloc(void *, size_t);
void __libc_free(void *);
}

namespace {
// initial-exec TLS in the executable: reading it allocates nothing
thread_local bool counting = false;
thread_local uint64_t count = 0;
inline void note() { if (counting) ++count; }
}  // namespace

extern "C" {
void *malloc(size_t n) { note(); return __libc_malloc(n); }
void *calloc(size_t n, size_t m) { note(); return __libc_calloc(n, m); }
void *realloc(void *p, size_t n) { note(); return __libc_realloc(p, n); }
void free(void *p) { __libc_free(p); }
}

namespace servo::rt {
void count_allocations(bool on)
{
    if (on && !counting) count = 0;
    counting = on;
}
uint64_t allocations() { return count; }
}  // namespace servo::rt
