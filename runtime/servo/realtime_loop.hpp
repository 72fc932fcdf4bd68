// The servo loop on the wall clock (hapgen_servo CONFIG --realtime): the controller in its
// own thread, paced by absolute CLOCK_MONOTONIC deadlines at controller_rate, against a
// robot process (hapgen_robot_sim, started here unless --robot PORT names one already
// running) over the protocol of robot_link.hpp.  The control thread reads, steps the
// controller and writes; it does not allocate, lock or do file I/O after start-up (the
// allocations are counted: "allocations" in the summary); log rows go through a
// lock-free ring to a writer thread.  Late, lost or missing samples, a dead robot
// process and the controller's own monitors (jitter on the real clock) end in the safe
// stop: zero torque, the reason, exit 3.  Per-tick timing (period, lateness, read-to-write
// latency, CPU time) goes to realtime.timing_log for the plots.
#pragma once

#include "realtime.hpp"
#include "robot_link.hpp"
#include "servo.hpp"

#include <algorithm>
#include <atomic>
#include <cmath>
#include <csignal>
#include <memory>
#include <cstdio>
#include <cstring>
#include <spawn.h>
#include <sys/wait.h>
#include <thread>
#include <unistd.h>

extern char **environ;

namespace servo::rt {

// The robot process started by the servo loop: hapgen_robot_sim next to this executable.
class RobotProcess {
public:
    RobotProcess(const std::string &config)
    {
        char self[4096];
        const ssize_t n = readlink("/proc/self/exe", self, sizeof self - 1);
        if (n <= 0) throw std::runtime_error("cannot find this executable's directory");
        self[n] = 0;
        std::string exe(self);
        exe = exe.substr(0, exe.rfind('/') + 1) + "hapgen_robot_sim";
        if (access(exe.c_str(), X_OK) != 0)
            throw std::runtime_error("--realtime needs the robot process " + exe +
                                     " (build the target hapgen_robot_sim)");
        int out[2];
        if (pipe(out) != 0) throw std::runtime_error("pipe failed");
        posix_spawn_file_actions_t fa;
        posix_spawn_file_actions_init(&fa);
        posix_spawn_file_actions_adddup2(&fa, out[1], 1);
        posix_spawn_file_actions_addclose(&fa, out[0]);
        std::string cfg = config;
        char *args[] = {exe.data(), cfg.data(), nullptr};
        if (posix_spawn(&pid_, exe.c_str(), &fa, nullptr, args, environ) != 0)
            throw std::runtime_error("cannot start " + exe);
        posix_spawn_file_actions_destroy(&fa);
        close(out[1]);
        FILE *f = fdopen(out[0], "r");
        char line[200] = {};
        unsigned p = 0;
        if (!f || !std::fgets(line, sizeof line, f) ||
            std::sscanf(line, "listening on 127.0.0.1:%u", &p) != 1 || p == 0 || p > 65535) {
            if (f) std::fclose(f);
            wait_exit(0.5);
            throw std::runtime_error("the robot process did not start (see its message above)");
        }
        std::fclose(f);
        port_ = static_cast<uint16_t>(p);
        std::fprintf(stderr, "robot process %s pid %d on udp 127.0.0.1:%u\n", exe.c_str(),
                     static_cast<int>(pid_), p);
    }
    ~RobotProcess() { wait_exit(1.0); }
    uint16_t port() const { return port_; }
    // From the writer thread: has it exited?  (reaps it; the text in `why`)
    bool exited(char *why, size_t n)
    {
        if (reaped_) return true;
        int st = 0;
        if (waitpid(pid_, &st, WNOHANG) != pid_) return false;
        reaped_ = true;
        if (WIFSIGNALED(st))
            std::snprintf(why, n, "robot process %d died: killed by signal %d (%s)",
                          static_cast<int>(pid_), WTERMSIG(st), strsignal(WTERMSIG(st)));
        else
            std::snprintf(why, n, "robot process %d exited with status %d",
                          static_cast<int>(pid_), WEXITSTATUS(st));
        return true;
    }
    void wait_exit(double timeout_s)
    {
        char buf[200];
        for (int i = 0; i < timeout_s * 1000 && !exited(buf, sizeof buf); ++i)
            sleep_until(now_ns() + 1000000);
        if (!reaped_) {
            kill(pid_, SIGKILL);
            waitpid(pid_, nullptr, 0);
            reaped_ = true;
        }
    }

private:
    pid_t pid_ = -1;
    uint16_t port_ = 0;
    bool reaped_ = false;
};

struct TickTiming {
    double period, late, latency, cpu, age;   // [s] wake to wake, wake - deadline,
                                              // wake to torques sent, thread CPU, sample age
};

inline double pct(std::vector<double> v, double p)
{
    if (v.empty()) return 0.0;
    const size_t k = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1)));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[k];
}

// Run `ticks` control periods on the wall clock.  `row(log, truth, out, V)` writes a log
// row (the same rows as the simulated-time loop), `value(truth)` gives its V column.
template <class Ctrl, class Out, class Row, class Value>
int run_realtime(const Config &cfg, const std::string &config_path, int robot_port,
                 double duration, double dt_c, int log_every, Ctrl &controller, FILE *log,
                 Row row, Value value)
{
    const int64_t dt_ns = std::llround(dt_c * 1e9);
    const int64_t phase_ns = std::llround(cfg.num("realtime.phase") * dt_ns);
    if (!(cfg.num("realtime.phase") >= 0 && cfg.num("realtime.phase") < 1))
        throw std::runtime_error("config key realtime.phase must be in [0, 1) (a fraction of "
                                 "the period), got " + cfg.str("realtime.phase"));
    const double stall_at = cfg.num("fault.stall_at"), jitter_at = cfg.num("fault.jitter_at");
    const int64_t jitter_by_ns = std::llround(cfg.num("fault.jitter_by") * 1e9);
    const long ticks = std::lround(duration / dt_c);
    std::unique_ptr<RobotProcess> child;
    if (robot_port < 0) child = std::make_unique<RobotProcess>(config_path);
    link::RemoteRobot robot(cfg, child ? child->port() : static_cast<uint16_t>(robot_port));
    std::string reason, ctrl_reason;

    struct Record { link::PlantTruth truth; Out out; };
    SpscRing<Record> ring(1 << 14);
    std::vector<TickTiming> timing(std::min(static_cast<size_t>(ticks), MAX_TIMING_SAMPLES));
    std::atomic<bool> done{false}, peer_dead{false};
    char dead_why[256] = {}, why[320] = {};
    uint64_t overruns = 0, dropped_rows = 0, allocs = 0, startup_allocs = 0;
    long tick_count = 0;
    std::atomic<long> progress{0};
    Grants grants;
    double t_end = 0.0;

    std::thread writer([&] {
        Record rec;
        long shown = -1;
        const long every = std::max(1L, ticks / 100);
        for (;;) {
            bool any = false;
            const long at = progress.load(std::memory_order_relaxed) / every;
            if (at != shown) {
                shown = at;
                std::fprintf(stderr, "progress %.3f\n", static_cast<double>(at * every) / ticks);
            }
            while (ring.pop(rec)) {
                row(log, rec.truth, rec.out, value(rec.truth));
                any = true;
            }
            if (child && !peer_dead.load() && child->exited(dead_why, sizeof dead_why))
                peer_dead.store(true, std::memory_order_release);
            if (!any && done.load(std::memory_order_acquire)) {
                if (!ring.pop(rec)) break;
                row(log, rec.truth, rec.out, value(rec.truth));
            }
            if (!any) sleep_until(now_ns() + 1000000);
        }
    });

    std::atomic<bool> started{false};
    std::thread control([&] {
        count_allocations(true);
        // memory locking and the scheduling class first: mlockall takes tens of ms
        grants = request_realtime("hapgen_servo", 80);
        prefault_stack();
        if (!robot.start(5.0, reason)) {
            done.store(true);
            return;
        }
        started.store(true);
        SensorReading reading;
        Out out;
        Record rec;
        Vec6 zero = Vec6::Zero();
        startup_allocs = allocations();
        count_allocations(false);
        count_allocations(true);        // from here on: the steady state, counted from 0
        const int64_t t0 = robot.t0_ns() + phase_ns;
        // the first tick: the next deadline still ahead (sample 0 may be a little old)
        long k = std::max(0L, static_cast<long>((now_ns() - t0) / dt_ns) + 1);
        int64_t prev_wake = t0 + (k - 1) * dt_ns;      // the first period counts as nominal
        bool jittered = false;
        for (; k < ticks; ++k) {
            int64_t deadline = t0 + k * dt_ns;
            const double t_sched = k * dt_c;
            if (jitter_at >= 0 && !jittered && t_sched >= jitter_at) {
                deadline += jitter_by_ns;   // the injected fault: this tick late (2 ms default)
                jittered = true;
            }
            sleep_until(deadline);
            const int64_t wake = now_ns(), cpu0 = thread_cpu_ns();
            if (tick_count == 0) prev_wake = wake - dt_ns;
            if (wake - deadline > dt_ns) {          // missed deadlines: skip to the current one
                const long skip = static_cast<long>((wake - deadline) / dt_ns);
                overruns += skip;
                k += skip;
            }
            bool stop = false;
            if (peer_dead.load(std::memory_order_acquire)) {
                std::snprintf(why, sizeof why, "%s", dead_why);
                stop = true;
            } else if (!robot.poll(wake, why, sizeof why)) {
                stop = true;
            }
            if (!stop) {
                robot.read(reading);
                controller.step(reading, (wake - prev_wake) * 1e-9, out);
                if (!(stall_at >= 0 && robot.newest().t_plant >= stall_at))
                    robot.write(out.stop ? zero : out.tau);
                stop = out.stop;
                if (stop) ctrl_reason = out.reason;    // after the count: the loop ends
            } else {
                robot.write(zero);
                out.tau.setZero();        // the log's stop row shows the safe stop's torques
            }
            const int64_t sent = now_ns();
            if (tick_count < static_cast<long>(timing.size()))
                timing[tick_count] = {(wake - prev_wake) * 1e-9, (wake - deadline) * 1e-9, (sent - wake) * 1e-9,
                                      (thread_cpu_ns() - cpu0) * 1e-9,
                                      (wake - robot.newest().t_sample_ns) * 1e-9};
            prev_wake = wake;
            ++tick_count;
            progress.store(k, std::memory_order_relaxed);
            if (!stop) allocs = allocations();
            if (k % log_every == 0 || stop) {
                rec.truth.set(robot.newest());
                rec.out = out;
                if (!ring.push(rec)) ++dropped_rows;
            }
            if (stop) break;
        }
        t_end = robot.newest().t_plant;
        count_allocations(false);
    });
    const int64_t wall0 = now_ns();
    control.join();
    const double wall = (now_ns() - wall0) * 1e-9;
    if (!started.load()) {
        writer.join();
        std::fclose(log);
        throw std::runtime_error(reason);
    }
    // the reason is a stop's (the controller's, or the link's); the loop is over
    reason = why[0] ? std::string(why) : ctrl_reason;
    robot.write(Vec6::Zero());
    robot.bye();
    done.store(true, std::memory_order_release);
    writer.join();
    std::fclose(log);

    // per-tick timing: the period is wake to wake
    std::vector<double> jit, lat, cpu;
    FILE *tf = std::fopen(cfg.str("realtime.timing_log").c_str(), "w");
    if (tf) std::fprintf(tf, "tick,period[s],late[s],latency[s],cpu[s],sample_age[s]\n");
    const size_t n = std::min(static_cast<size_t>(tick_count), timing.size());
    double max_period = 0.0;
    for (size_t i = 0; i < n; ++i) {
        TickTiming &tt = timing[i];
        jit.push_back(std::fabs(tt.period - dt_c));
        lat.push_back(tt.latency);
        cpu.push_back(tt.cpu);
        max_period = std::max(max_period, tt.period);
        if (tf) std::fprintf(tf, "%zu,%.9g,%.9g,%.9g,%.9g,%.9g\n", i, tt.period, tt.late,
                             tt.latency, tt.cpu, tt.age);
    }
    if (tf) std::fclose(tf);
    if (child) child->wait_exit(1.0);
    for (auto &c : reason)
        if (c == '"' || c == '\\') c = '\'';
    auto esc = [](std::string s) { for (auto &c : s) if (c == '"' || c == '\\') c = '\''; return s; };
    std::fprintf(stderr, "progress 1.000\n");
    std::printf("{\"status\": \"%s\", \"reason\": \"%s\", \"t_end\": %.6f, "
                "\"controller_ns_median\": %.1f, \"controller_ns_p99\": %.1f, "
                "\"plant_ns_median\": null, \"wall_s\": %.3f, \"realtime_factor\": %.3f, "
                "\"steps\": %ld, \"realtime\": {\"rate_hz\": %.6g, \"ticks\": %ld, "
                "\"overruns\": %llu, \"missed_samples\": %llu, \"lost_samples\": %llu, "
                "\"log_rows_dropped\": %llu, \"allocations\": %llu, "
                "\"allocations_startup\": %llu, \"jitter_s_p50\": %.9g, \"jitter_s_p99\": "
                "%.9g, \"jitter_s_max\": %.9g, \"period_s_max\": %.9g, \"latency_s_p50\": "
                "%.9g, \"latency_s_p99\": %.9g, \"latency_s_max\": %.9g, \"cpu_s_p50\": %.9g, "
                "\"cpu_s_p99\": %.9g, \"cpu_s_max\": %.9g, \"mlock\": \"%s\", \"sched\": "
                "\"%s\", \"timing_log\": \"%s\", \"sample_timeout_s\": %.9g}}\n",
                reason.empty() ? "ok" : "stopped", reason.c_str(), t_end,
                pct(cpu, 0.5) * 1e9, pct(cpu, 0.99) * 1e9, wall, t_end / std::max(wall, 1e-9),
                tick_count, 1.0 / dt_c, tick_count,
                static_cast<unsigned long long>(overruns),
                static_cast<unsigned long long>(robot.missed()),
                static_cast<unsigned long long>(robot.lost()),
                static_cast<unsigned long long>(dropped_rows),
                static_cast<unsigned long long>(allocs),
                static_cast<unsigned long long>(startup_allocs), pct(jit, 0.5), pct(jit, 0.99),
                pct(jit, 1.0), max_period, pct(lat, 0.5), pct(lat, 0.99), pct(lat, 1.0),
                pct(cpu, 0.5), pct(cpu, 0.99), pct(cpu, 1.0), esc(grants.mlock).c_str(),
                esc(grants.sched).c_str(), esc(cfg.str("realtime.timing_log")).c_str(),
                cfg.num("realtime.sample_timeout"));
    return reason.empty() ? 0 : 3;
}

}  // namespace servo::rt
