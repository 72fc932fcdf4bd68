// The robot behind an interface: the packet protocol between the servo loop and a robot
// process (hapgen_robot_sim, or a user's driver speaking the same protocol), over UDP on
// the loopback interface, and RemoteRobot, the RobotIO of the controller's side.
//
// Protocol (version 1; little-endian, the host's doubles; one datagram per packet; layout
// in runtime/README.md):
//   controller -> robot  Command {magic, version, kind, seq, sample_seq, t_send_ns, tau[6]}
//     kind HELLO starts the robot's clock, TORQUE sets the held torques [N m], BYE ends it;
//   robot -> controller  Sample  {magic, version, kind = SAMPLE, seq, t_sample_ns, t0_ns, t_plant,
//     q_encoder[6], ft[6], powered, and the simulation's truth (q, qd, hand wrench, kinetic
//     energy) that a real robot leaves at NaN, and the robot's stop reason}.
// Samples come at the controller rate, seq 0, 1, 2, ... sent at t0 + seq / rate
// (CLOCK_MONOTONIC, t0 = the robot's start); a gap in seq is a lost sample.
#pragma once

#include "servo.hpp"

#include <cstddef>
#include <cstdint>
#include <netinet/in.h>

namespace servo::link {

constexpr uint32_t MAGIC = 0x48415047;     // "HAPG"
constexpr uint16_t VERSION = 1;
enum Kind : uint16_t { HELLO = 1, TORQUE = 2, BYE = 3, SAMPLE = 16 };

struct Command {
    uint32_t magic = MAGIC;
    uint16_t version = VERSION;
    uint16_t kind = TORQUE;
    uint64_t seq = 0;           // the controller's tick
    uint64_t sample_seq = 0;    // the sample these torques answer
    int64_t t_send_ns = 0;      // CLOCK_MONOTONIC at sending
    double tau[6] = {};         // [N m]
};

struct Sample {
    uint32_t magic = MAGIC;
    uint16_t version = VERSION;
    uint16_t kind = SAMPLE;
    uint64_t seq = 0;           // 0, 1, 2, ... one per controller period
    int64_t t_sample_ns = 0;    // CLOCK_MONOTONIC when the sample was taken
    int64_t t0_ns = 0;          // CLOCK_MONOTONIC of seq 0's schedule: sample k is due at
                                // t0 + k / rate
    double t_plant = 0.0;       // [s] the robot's time of the reading
    double q_encoder[6] = {};   // [rad]
    double ft[6] = {};          // [N, N m] flange frame
    uint32_t powered = 1;       // 0: the robot cut its power (reason below)
    uint32_t pad = 0;
    // the simulation's truth, for the log (NaN from a real robot)
    double q[6] = {}, qd[6] = {}, f_hand[3] = {}, m_hand[3] = {}, kinetic_energy = 0.0;
    char reason[160] = {};      // why the power was cut, NUL-terminated
};

// The layout documented in runtime/README.md (a driver in another language relies on it).
static_assert(sizeof(Command) == 80 && offsetof(Command, tau) == 32, "Command layout");
static_assert(sizeof(Sample) == 456 && offsetof(Sample, t_plant) == 32 &&
              offsetof(Sample, q_encoder) == 40 && offsetof(Sample, ft) == 88 &&
              offsetof(Sample, powered) == 136 && offsetof(Sample, q) == 144 &&
              offsetof(Sample, kinetic_energy) == 288 && offsetof(Sample, reason) == 296,
              "Sample layout");

// The true state of the plant at a sample, with the accessors the log rows read (as the
// SimulatedPuma has them).
class PlantTruth {
public:
    void set(const Sample &s);
    double time() const { return t_; }
    const Vec6 &q() const { return q_; }
    const Vec6 &qd() const { return qd_; }
    const Vec3 &hand_force() const { return f_; }
    const Vec3 &hand_moment() const { return m_; }
    double kinetic_energy() const { return ke_; }
    const puma560_params &params() const { return p_; }

private:
    double t_ = 0.0, ke_ = 0.0;
    Vec6 q_ = Vec6::Zero(), qd_ = Vec6::Zero();
    Vec3 f_ = Vec3::Zero(), m_ = Vec3::Zero();
    puma560_params p_ = PUMA560_PARAMS_DEFAULT;
};

// A UDP socket on 127.0.0.1 (port 0: any free port), non-blocking.
int open_socket(uint16_t port, uint16_t &bound_port);

// The controller's side: a RobotIO over the protocol.  poll() drains the socket before
// each tick and checks the newest sample: late (older than realtime.sample_timeout),
// lost (a gap in seq of more than realtime.max_lost), the robot's power cut, or the peer
// gone (ICMP port unreachable on loopback); each is a stop with the reason in words.
// Nothing here allocates after construction.
class RemoteRobot : public RobotIO {
public:
    RemoteRobot(const Config &cfg, uint16_t robot_port);
    ~RemoteRobot() override;
    // Send HELLO and wait (up to timeout_s) for sample 0; false with the reason if none.
    bool start(double timeout_s, std::string &reason);
    // Drain the socket; false (and `why` filled, no allocation beyond that) on a stop.
    bool poll(int64_t now_ns, char *why, size_t why_size);
    void read(SensorReading &out) override;
    void write(const Vec6 &tau) override;
    void bye();
    const Sample &newest() const { return last_; }
    uint64_t missed() const { return missed_; }     // ticks with no new sample (held)
    uint64_t lost() const { return lost_; }         // samples never received (seq gaps)
    int64_t t0_ns() const { return last_.t0_ns; }
    uint64_t tick() const { return tick_; }

private:
    int fd_ = -1;
    sockaddr_in peer_{};
    Sample last_{}, buf_{};
    bool fresh_ = false;
    uint64_t tick_ = 0, missed_ = 0, lost_ = 0;
    int64_t timeout_ns_;
    int max_lost_;
};

}  // namespace servo::link
