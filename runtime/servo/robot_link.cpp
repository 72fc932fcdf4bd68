// See robot_link.hpp.
#include "robot_link.hpp"
#include "realtime.hpp"

#include <arpa/inet.h>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fcntl.h>
#include <stdexcept>
#include <sys/socket.h>
#include <unistd.h>

namespace servo::link {

void PlantTruth::set(const Sample &s)
{
    t_ = s.t_plant;
    ke_ = s.kinetic_energy;
    for (int i = 0; i < 6; ++i) {
        q_[i] = s.q[i];
        qd_[i] = s.qd[i];
    }
    for (int i = 0; i < 3; ++i) {
        f_[i] = s.f_hand[i];
        m_[i] = s.m_hand[i];
    }
}

int open_socket(uint16_t port, uint16_t &bound_port)
{
    const int fd = socket(AF_INET, SOCK_DGRAM, 0);
    if (fd < 0) throw std::runtime_error(std::string("socket: ") + std::strerror(errno));
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(port);
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(fd, reinterpret_cast<sockaddr *>(&a), sizeof a) < 0) {
        const std::string why = std::strerror(errno);
        close(fd);
        throw std::runtime_error("cannot bind 127.0.0.1:" + std::to_string(port) + ": " + why);
    }
    socklen_t len = sizeof a;
    getsockname(fd, reinterpret_cast<sockaddr *>(&a), &len);
    bound_port = ntohs(a.sin_port);
    fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
    return fd;
}

static double positive(const Config &cfg, const char *key)
{
    const double v = cfg.num(key);
    if (!(v > 0.0 && std::isfinite(v)))
        throw std::runtime_error(std::string("config key ") + key + " must be > 0, got " +
                                 cfg.str(key));
    return v;
}

RemoteRobot::RemoteRobot(const Config &cfg, uint16_t robot_port)
    : timeout_ns_(static_cast<int64_t>(positive(cfg, "realtime.sample_timeout") * 1e9)),
      max_lost_(static_cast<int>(cfg.num("realtime.max_lost")))
{
    if (!(cfg.num("realtime.max_lost") >= 0))
        throw std::runtime_error("config key realtime.max_lost must be >= 0, got " +
                                 cfg.str("realtime.max_lost"));
    uint16_t mine;
    fd_ = open_socket(0, mine);
    peer_.sin_family = AF_INET;
    peer_.sin_port = htons(robot_port);
    peer_.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    // connected: only the robot's datagrams arrive, and a dead peer shows as ECONNREFUSED
    if (connect(fd_, reinterpret_cast<sockaddr *>(&peer_), sizeof peer_) < 0)
        throw std::runtime_error(std::string("connect to the robot: ") + std::strerror(errno));
}

RemoteRobot::~RemoteRobot()
{
    if (fd_ >= 0) close(fd_);
}

bool RemoteRobot::start(double timeout_s, std::string &reason)
{
    Command hello;
    hello.kind = HELLO;
    const int64_t t_end = rt::now_ns() + static_cast<int64_t>(timeout_s * 1e9);
    int64_t next_hello = 0;
    while (rt::now_ns() < t_end) {
        if (rt::now_ns() >= next_hello) {       // datagrams can be lost: repeat every 50 ms
            hello.t_send_ns = rt::now_ns();
            send(fd_, &hello, sizeof hello, 0);
            next_hello = rt::now_ns() + 50000000;
        }
        const ssize_t n = recv(fd_, &buf_, sizeof buf_, 0);
        if (n == static_cast<ssize_t>(sizeof buf_) && buf_.magic == MAGIC &&
            buf_.version == VERSION && buf_.kind == SAMPLE) {
            last_ = buf_;
            fresh_ = true;
            return true;
        }
        if (n > 0) {
            reason = "the robot answered with a packet that is not a version-1 sample (" +
                     std::to_string(n) + " bytes)";
            return false;
        }
        rt::sleep_until(rt::now_ns() + 100000);
    }
    reason = "no sample from the robot within " + format_g(timeout_s) + " s of HELLO";
    return false;
}

bool RemoteRobot::poll(int64_t now_ns, char *why, size_t why_size)
{
    bool got = false;
    uint64_t gap = 0, gap_from = 0;      // the longest run of seq numbers never received
    for (;;) {
        const ssize_t n = recv(fd_, &buf_, sizeof buf_, 0);
        if (n < 0) {
            if (errno == EAGAIN || errno == EWOULDBLOCK) break;
            if (errno == EINTR) continue;
            std::snprintf(why, why_size, "robot peer gone: %s (no process on 127.0.0.1:%d)",
                          std::strerror(errno), ntohs(peer_.sin_port));
            return false;
        }
        if (n != static_cast<ssize_t>(sizeof buf_) || buf_.magic != MAGIC ||
            buf_.version != VERSION || buf_.kind != SAMPLE) {
            std::snprintf(why, why_size, "robot sent a malformed packet (%zd bytes, magic "
                          "%08x, version %u): protocol error", n, buf_.magic, buf_.version);
            return false;
        }
        if (buf_.seq <= last_.seq) continue;     // a stale (reordered or delayed) sample
        // samples queued behind each other (a late wake) are superseded, not lost
        const uint64_t g = buf_.seq - last_.seq - 1;
        lost_ += g;
        if (g > gap) {
            gap = g;
            gap_from = last_.seq + 1;
        }
        last_ = buf_;
        got = true;
    }
    ++tick_;
    if (gap > static_cast<uint64_t>(max_lost_)) {
        std::snprintf(why, why_size, "lost samples: %llu in a row (seq %llu to %llu), more "
                      "than realtime.max_lost = %d", static_cast<unsigned long long>(gap),
                      static_cast<unsigned long long>(gap_from),
                      static_cast<unsigned long long>(gap_from + gap - 1), max_lost_);
        return false;
    }
    if (!got && !fresh_) ++missed_;
    fresh_ = false;
    const int64_t age = now_ns - last_.t_sample_ns;
    if (age > timeout_ns_) {
        std::snprintf(why, why_size, "late sample: the newest (seq %llu) is %.2f ms old, more "
                      "than realtime.sample_timeout = %.2f ms",
                      static_cast<unsigned long long>(last_.seq), age * 1e-6, timeout_ns_ * 1e-6);
        return false;
    }
    if (!last_.powered) {
        last_.reason[sizeof last_.reason - 1] = 0;
        std::snprintf(why, why_size, "the robot cut its power: %s", last_.reason);
        return false;
    }
    return true;
}

void RemoteRobot::read(SensorReading &out)
{
    out.t = last_.t_plant;
    for (int i = 0; i < 6; ++i) {
        out.q_encoder[i] = last_.q_encoder[i];
        out.ft[i] = last_.ft[i];
    }
}

void RemoteRobot::write(const Vec6 &tau)
{
    Command c;
    c.seq = tick_;
    c.sample_seq = last_.seq;
    for (int i = 0; i < 6; ++i) c.tau[i] = tau[i];
    c.t_send_ns = rt::now_ns();
    send(fd_, &c, sizeof c, 0);      // a full or refused socket: the next poll reports it
}

void RemoteRobot::bye()
{
    Command c;
    c.kind = BYE;
    c.t_send_ns = rt::now_ns();
    send(fd_, &c, sizeof c, 0);
}

}  // namespace servo::link
