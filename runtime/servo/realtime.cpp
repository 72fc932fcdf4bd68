// See realtime.hpp.
#include "realtime.hpp"

#include <cerrno>
#include <cstdio>
#include <cstring>
#include <pthread.h>
#include <sched.h>
#include <sys/mman.h>

namespace servo::rt {

int64_t now_ns()
{
    timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

int64_t thread_cpu_ns()
{
    timespec ts;
    clock_gettime(CLOCK_THREAD_CPUTIME_ID, &ts);
    return static_cast<int64_t>(ts.tv_sec) * 1000000000 + ts.tv_nsec;
}

void sleep_until(int64_t t_ns)
{
    timespec ts;
    ts.tv_sec = static_cast<time_t>(t_ns / 1000000000);
    ts.tv_nsec = static_cast<long>(t_ns % 1000000000);
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
}

Grants request_realtime(const char *who, int priority)
{
    Grants g;
    static bool locked = false, tried = false;
    static std::string mlock_text;
    if (!tried) {
        tried = true;
        if (mlockall(MCL_CURRENT | MCL_FUTURE) == 0) {
            locked = true;
            mlock_text = "ok";
        } else {
            mlock_text = std::string("refused (") + std::strerror(errno) +
                         "; RLIMIT_MEMLOCK or CAP_IPC_LOCK): memory may be paged out";
            std::fprintf(stderr, "%s: mlockall %s; running anyway\n", who, mlock_text.c_str());
        }
    }
    g.mlock = mlock_text;
    g.mlock_ok = locked;
    sched_param sp{};
    sp.sched_priority = priority;
    const int err = pthread_setschedparam(pthread_self(), SCHED_FIFO, &sp);
    if (err == 0) {
        g.sched_ok = true;
        g.sched = "SCHED_FIFO priority " + std::to_string(priority);
    } else {
        g.sched = std::string("SCHED_OTHER: SCHED_FIFO refused (") + std::strerror(err) +
                  "; needs CAP_SYS_NICE or RLIMIT_RTPRIO)";
        std::fprintf(stderr, "%s: %s; running anyway\n", who, g.sched.c_str());
    }
    return g;
}

void prefault_stack(size_t bytes)
{
    // a volatile buffer the compiler cannot drop; the stack pages are then resident
    volatile char *buf = static_cast<volatile char *>(__builtin_alloca(bytes));
    for (size_t i = 0; i < bytes; i += 4096) buf[i] = 0;
}

}  // namespace servo::rt
