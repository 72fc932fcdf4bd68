// hapgen_robot_sim CONFIG [--port P]: the simulated PUMA 560 and the simulated hand as a
// robot process behind the protocol of robot_link.hpp, stepping the plant in wall time.
//
// Binds 127.0.0.1:P (0 or absent: any free port), prints "listening on 127.0.0.1:PORT" on
// stdout, waits for the controller's HELLO, then runs its clock: a plant step every
// 1/plant_rate s on absolute CLOCK_MONOTONIC deadlines, the newest torque command applied
// at each step (zero-order hold), a sample (encoders, transducer, and the simulation's
// truth) sent every 1/controller_rate s.  The plant's watchdog (safety.watchdog) runs on
// this wall clock.  Ends on BYE, on no command for realtime.peer_timeout s, or at
// duration + 1 s.  Faults for the tests: fault.drop_samples_at (s) with fault.drop_samples
// (that many samples not sent; -1: none after it), fault.delay_samples_at (s) with
// fault.delay_samples_by (s: every sample from then on is sent that much later).
// Exit codes: 0 ended, 2 bad configuration or no controller.
#include "realtime.hpp"
#include "robot_link.hpp"
#include "servo.hpp"

#include <cerrno>
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

using namespace servo;
using namespace servo::link;

namespace {

struct Pending {
    Sample s;
    int64_t send_at = 0;
};

void fill_sample(Sample &s, const SimulatedPuma &robot, const SensorReading &r)
{
    s.t_plant = robot.time();
    for (int i = 0; i < 6; ++i) {
        s.q_encoder[i] = r.q_encoder[i];
        s.ft[i] = r.ft[i];
        s.q[i] = robot.q()[i];
        s.qd[i] = robot.qd()[i];
    }
    for (int i = 0; i < 3; ++i) {
        s.f_hand[i] = robot.hand_force()[i];
        s.m_hand[i] = robot.hand_moment()[i];
    }
    s.kinetic_energy = robot.kinetic_energy();
    s.powered = robot.powered() ? 1 : 0;
    std::snprintf(s.reason, sizeof s.reason, "%s", robot.trip_reason().c_str());
}

int serve(const Config &cfg, uint16_t port)
{
    const double rc = cfg.num("controller_rate"), rp = cfg.num("plant_rate");
    if (!(rc >= 1 && rp >= rc && std::fmod(rp, rc) == 0.0 && rp <= MAX_RATE))
        throw std::runtime_error("plant_rate must be an integer multiple of controller_rate");
    const int substeps = static_cast<int>(rp / rc);
    const int64_t dt_p_ns = static_cast<int64_t>(std::llround(1e9 / rp));
    const int64_t dt_c_ns = dt_p_ns * substeps;
    const double duration = cfg.num("duration"), peer_timeout = cfg.num("realtime.peer_timeout");
    const double drop_at = cfg.num("fault.drop_samples_at"), delay_at = cfg.num("fault.delay_samples_at");
    const double n_drop = cfg.num("fault.drop_samples"), delay_by = cfg.num("fault.delay_samples_by");

    const auto q0v = cfg.vec("robot.q0", 6);
    Vec6 q0;
    for (int i = 0; i < 6; ++i) q0[i] = q0v[i];
    torus_params tp = TORUS_PARAMS_DEFAULT;
    if (cfg.str("display") != "dumbbell") {
        // the hand's targets lie on the display's torus, placed as the controller places it
        Controller placed(cfg, q0);
        tp = placed.torus();
    }
    SimulatedUser user(cfg, tp);
    if (cfg.str("display") == "dumbbell") {
        const Pose p0 = pose(PUMA560_PARAMS_DEFAULT, q0);
        user.set_grip(p0.x, p0.R);
    }
    SimulatedPuma robot(cfg, user, q0);
    // before announcing the port: mlockall takes tens of ms
    const rt::Grants g = rt::request_realtime("hapgen_robot_sim", 70);
    rt::prefault_stack();
    uint16_t bound;
    const int fd = open_socket(port, bound);
    std::printf("listening on 127.0.0.1:%u\n", bound);
    std::fflush(stdout);

    // wait for HELLO (10 s), then talk only to its sender
    Command cmd;
    sockaddr_in peer{};
    socklen_t plen = sizeof peer;
    const int64_t give_up = rt::now_ns() + 10000000000LL;
    for (;;) {
        const ssize_t n = recvfrom(fd, &cmd, sizeof cmd, 0, reinterpret_cast<sockaddr *>(&peer), &plen);
        if (n == static_cast<ssize_t>(sizeof cmd) && cmd.magic == MAGIC && cmd.kind == HELLO) break;
        if (rt::now_ns() > give_up) {
            std::fprintf(stderr, "hapgen_robot_sim: no HELLO from a controller within 10 s\n");
            return 2;
        }
        rt::sleep_until(rt::now_ns() + 1000000);
    }
    connect(fd, reinterpret_cast<sockaddr *>(&peer), sizeof peer);

    std::vector<Pending> queue(4096);         // delayed samples in flight (a ring)
    size_t q_head = 0, q_tail = 0;
    SensorReading reading;
    Sample s;
    uint64_t seq = 0, last_cmd_seq = 0, late_steps = 0, dropped = 0;
    int64_t max_lag = 0;
    const int64_t t0 = rt::now_ns() + 2000000;   // the schedule of sample 0
    int64_t last_cmd = t0, next = t0;
    s.t0_ns = t0;
    bool bye = false;
    double cmd_tau[6] = {};
    const int64_t watchdog_ns = std::llround(cfg.num("safety.watchdog") * 1e9);
    const char *end = "duration + 1 s reached";
    for (long k = 0;; ++k) {
        rt::sleep_until(next);
        const int64_t now = rt::now_ns();
        if (now - next > dt_p_ns) ++late_steps;
        max_lag = std::max(max_lag, now - next);
        // the newest torques (zero-order hold until the next command)
        for (;;) {
            const ssize_t n = recv(fd, &cmd, sizeof cmd, 0);
            if (n < 0) break;
            if (n != static_cast<ssize_t>(sizeof cmd) || cmd.magic != MAGIC) continue;
            if (cmd.kind == BYE) bye = true;
            if (cmd.kind == TORQUE && cmd.seq >= last_cmd_seq) {
                last_cmd_seq = cmd.seq;
                robot.write(Eigen::Map<const Vec6>(cmd.tau));
                std::copy(cmd.tau, cmd.tau + 6, cmd_tau);
                last_cmd = now;
            }
        }
        // the watchdog on the wall clock: a plant that fell behind catches up in a burst of
        // steps, in which no command can arrive; while the last one is younger than
        // safety.watchdog of wall time it stays held (the plant-time watchdog sees it fresh)
        if (now - next > dt_p_ns && now - last_cmd <= watchdog_ns)
            robot.write(Eigen::Map<const Vec6>(cmd_tau));
        if (bye) { end = "BYE"; break; }
        if (now - last_cmd > static_cast<int64_t>(peer_timeout * 1e9)) {
            end = "no command for realtime.peer_timeout";
            break;
        }
        if (robot.time() > duration + 1.0) break;
        if (k % substeps == 0) {
            robot.read(reading);
            fill_sample(s, robot, reading);
            s.seq = seq++;
            s.t_sample_ns = rt::now_ns();     // taken now; a delayed send keeps this stamp
            const double t = robot.time();
            const bool drop = drop_at >= 0 && t >= drop_at - 1e-12 &&
                              (n_drop < 0 || t < drop_at + (n_drop - 0.5) / rc);
            if (drop) {
                ++dropped;
            } else if (delay_at >= 0 && t >= delay_at - 1e-12) {
                queue[q_head % queue.size()] = {s, now + static_cast<int64_t>(delay_by * 1e9)};
                if (q_head - q_tail < queue.size()) ++q_head;
            } else {
                send(fd, &s, sizeof s, 0);
            }
        }
        while (q_tail < q_head && queue[q_tail % queue.size()].send_at <= now) {
            const Sample &d = queue[q_tail++ % queue.size()].s;
            send(fd, &d, sizeof d, 0);      // late: its age at the controller shows it
        }
        robot.step(1.0 / rp);
        next += dt_p_ns;
        (void)dt_c_ns;
    }
    close(fd);
    std::fprintf(stderr, "hapgen_robot_sim: ended (%s) at t = %.4f s; %llu samples sent, "
                 "%llu dropped by fault; %llu plant steps late by more than a step, largest "
                 "lag %.3f ms; mlockall %s; %s\n", end, robot.time(),
                 static_cast<unsigned long long>(seq - dropped),
                 static_cast<unsigned long long>(dropped),
                 static_cast<unsigned long long>(late_steps), max_lag * 1e-6, g.mlock.c_str(),
                 g.sched.c_str());
    return 0;
}

}  // namespace

int main(int argc, char **argv)
{
    if (argc != 2 && !(argc == 4 && std::strcmp(argv[2], "--port") == 0)) {
        std::fprintf(stderr, "usage: %s CONFIG [--port P]\n", argv[0]);
        return 2;
    }
    try {
        Config cfg;
        cfg.load(argv[1]);
        const long port = argc == 4 ? std::strtol(argv[3], nullptr, 10) : 0;
        if (port < 0 || port > 65535) throw std::runtime_error("--port must be 0 to 65535");
        return serve(cfg, static_cast<uint16_t>(port));
    } catch (const std::exception &e) {
        std::fprintf(stderr, "hapgen_robot_sim: %s\n", e.what());
        return 2;
    }
}
