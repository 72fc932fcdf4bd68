// Real-time plumbing of the servo loop's --realtime mode: the monotonic clock, absolute
// deadlines, memory locking and a real-time scheduling class (asked for, and reported
// plainly when the system refuses them), a lock-free single-producer/single-consumer ring
// that takes the log out of the control thread, and the allocation counter that shows the
// control thread allocates nothing after start-up.  POSIX (Linux); no allocation after
// construction.
#pragma once

#include <atomic>
#include <cstddef>
#include <cstdint>
#include <string>
#include <time.h>
#include <vector>

namespace servo::rt {

// [ns] CLOCK_MONOTONIC, and this thread's CPU time (CLOCK_THREAD_CPUTIME_ID).
int64_t now_ns();
int64_t thread_cpu_ns();
// Sleep until the absolute CLOCK_MONOTONIC time t_ns (clock_nanosleep TIMER_ABSTIME;
// restarted on EINTR).  Returns at once if t_ns has passed.
void sleep_until(int64_t t_ns);

// What the system granted: "ok" or the refusal, in words, for the log and the summary.
struct Grants {
    std::string mlock;       // mlockall(MCL_CURRENT | MCL_FUTURE)
    std::string sched;       // SCHED_FIFO at the given priority, or what the thread runs at
    bool mlock_ok = false, sched_ok = false;
};
// Lock all memory (once per process) and put the calling thread in SCHED_FIFO at
// `priority`; never fails: a refusal is reported in the Grants and on stderr (prefixed
// by `who`), and the caller runs anyway.
Grants request_realtime(const char *who, int priority);
// Touch `bytes` of stack so that the control thread does not page-fault on it later.
void prefault_stack(size_t bytes = 256 * 1024);

// Allocation counter (alloc_count.cpp, linked into the executables): every malloc, calloc,
// realloc (and so every operator new) of the calling thread, while counting is on for it.
void count_allocations(bool on);
uint64_t allocations();               // of the calling thread, since it started counting

// Single-producer/single-consumer ring of T (a trivially copyable or a preallocated-slot
// type): push() never blocks or allocates (false when full: the caller counts a drop),
// pop() likewise.  Capacity is fixed at construction (rounded up to a power of two).
template <class T>
class SpscRing {
public:
    explicit SpscRing(size_t capacity) {
        size_t n = 1;
        while (n < capacity) n <<= 1;
        slots_.resize(n);
        mask_ = n - 1;
    }
    // Copy into the next slot (assignment into preallocated storage: no allocation for
    // trivially copyable T or for std::string members that fit their small buffer).
    bool push(const T &v) {
        const size_t head = head_.load(std::memory_order_relaxed);
        if (head - tail_.load(std::memory_order_acquire) > mask_) return false;
        slots_[head & mask_] = v;
        head_.store(head + 1, std::memory_order_release);
        return true;
    }
    bool pop(T &out) {
        const size_t tail = tail_.load(std::memory_order_relaxed);
        if (tail == head_.load(std::memory_order_acquire)) return false;
        out = slots_[tail & mask_];
        tail_.store(tail + 1, std::memory_order_release);
        return true;
    }

private:
    std::vector<T> slots_;
    size_t mask_ = 0;
    alignas(64) std::atomic<size_t> head_{0};
    alignas(64) std::atomic<size_t> tail_{0};
};

}  // namespace servo::rt
