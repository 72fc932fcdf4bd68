// hapgen_servo CONFIG (and hapgen_admittance CONFIG): the servo loop on the simulated PUMA
// with a simulated user; display = torus | shift, or (hapgen_admittance) dumbbell.
//
// The controller runs every 1/controller_rate s of simulated time with zero-order hold on
// its torques; the plant and the user are integrated at plant_rate.  Writes the CSV log
// named by the config, "progress <fraction>" lines on stderr, and one JSON summary line on
// stdout.  Exit codes: 0 ran to the end, 2 bad configuration, 3 a safety stop.
//
// --realtime: the same controller on the wall clock against the robot process
// hapgen_robot_sim (started here, or --robot PORT: one already listening on
// 127.0.0.1:PORT); see realtime_loop.hpp.
#include "servo.hpp"
#include "realtime_loop.hpp"
#ifdef HAPGEN_ADMITTANCE
#include "admittance.hpp"
#endif

#include <algorithm>
#include <charconv>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <iostream>

using namespace servo;

namespace {

double percentile(std::vector<double> v, double p)
{
    if (v.empty()) return 0.0;
    const size_t k = std::min(v.size() - 1, static_cast<size_t>(p * (v.size() - 1)));
    std::nth_element(v.begin(), v.begin() + k, v.end());
    return v[k];
}

// Significant digits of the log's numbers (log_digits, 9..17): 17 round-trips a double,
// for comparing the trajectories of two backends; set once in main before the loop.
int log_digits = 9;

// One CSV row, formatted with std::to_chars (Ryu): the text of printf's %.9g and %.6f at a
// fraction of its cost (printf was a third of a dumbbell scene's run time).
class Row {
public:
    explicit Row(FILE *f) : f_(f) {}
    ~Row() { buf_[n_++] = '\n'; std::fwrite(buf_, 1, n_, f_); }
    Row &time(double t) { return put(t, std::chars_format::fixed, 6); }
    Row &operator<<(double x) { comma(); return put(x, std::chars_format::general, log_digits); }
    Row &operator<<(int k) { comma(); n_ = std::to_chars(buf_ + n_, end(), k).ptr - buf_; return *this; }
    template <class V> Row &all(const V &v, int count) {
        for (int i = 0; i < count; ++i) *this << static_cast<double>(v[i]);
        return *this;
    }

private:
    void comma() { if (n_) buf_[n_++] = ','; }
    char *end() { return buf_ + sizeof buf_ - 2; }
    Row &put(double x, std::chars_format fmt, int precision) {
        n_ = std::to_chars(buf_ + n_, end(), x, fmt, precision).ptr - buf_;
        return *this;
    }
    FILE *f_;
    char buf_[2048];
    int n_ = 0;
};

void torus_header(FILE *f)
{
    std::fprintf(f, "t[s]");
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",q%d[rad]", i);
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",qd%d[rad/s]", i);
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",tau%d[N m]", i);
    std::fprintf(f, ",x[m],y[m],z[m],xvd[m],yvd[m],zvd[m],theta1[rad],theta2[rad],"
                    "e_normal[m],F_theta1[N],F_theta2[N],F_normal[N],Fu_x[N],Fu_y[N],Fu_z[N],"
                    "ft_x[N],ft_y[N],ft_z[N],V[J],wall[1]\n");
}

// Signed distance of the true handle position from the torus (outward +), m.  Robot: the
// SimulatedPuma, or the truth a robot process sends (link::PlantTruth).
// The models are the scene's backends (instances of their own, not the controller's).
template <class Robot>
double true_normal_error(const Robot &robot, const torus_params &tp, PumaModel &puma,
                         TorusModel &torus)
{
    double T[16], theta[2], xvd[3], Rv[9], S[36], Je[36];
    if (puma.fkine(&robot.params(), robot.q().data(), T) != PUMA560_OK) return NAN;
    const double x[3] = {T[3], T[7], T[11]};
    if (torus.impedance_terms(&tp, x, theta, xvd, Rv, S, Je) != TORUS_OK) return NAN;
    double e = 0.0;
    for (int i = 0; i < 3; ++i) e += (x[i] - xvd[i]) * Rv[3 * i + 2];
    return e;
}


template <class Robot>
void torus_row(FILE *log, const Robot &robot, const ControlOutput &out, double V)
{
    const Vec3 &fu = robot.hand_force();
    Row r(log);
    r.time(robot.time()).all(robot.q(), 6).all(robot.qd(), 6).all(out.tau, 6)
        .all(out.x_r, 3).all(out.x_vd, 3).all(out.theta, 2) << out.e_normal;
    r.all(out.display_force, 3).all(fu, 3).all(out.ft_filtered_force, 3) << V
        << (out.wall ? 1 : 0);
}

#ifdef HAPGEN_ADMITTANCE
void dumbbell_header(FILE *f)
{
    std::fprintf(f, "t[s]");
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",q%d[rad]", i);
    for (int i = 1; i <= 6; ++i) std::fprintf(f, ",tau%d[N m]", i);
    std::fprintf(f, ",x[m],y[m],z[m],xd[m],yd[m],zd[m],e_pos[m],e_rot[rad],vd_x[m/s],"
                    "vd_y[m/s],vd_z[m/s],F_x[N],F_y[N],F_z[N],sigma_min[1],mode[1],E[J],"
                    "W_user[J],D[J],Fu_x[N],Fu_y[N],Fu_z[N],Mu_x[N m],Mu_y[N m],Mu_z[N m],M_x[N m],"
                    "M_y[N m],M_z[N m],wd_x[rad/s],wd_y[rad/s],wd_z[rad/s],rd_x[rad],rd_y[rad],"
                    "rd_z[rad],rr_x[rad],rr_y[rad],rr_z[rad],spin1[rad/s],spin2[rad/s]\n");
}

template <class Robot>
void dumbbell_row(FILE *log, const Robot &robot, const AdmittanceOutput &out, double)
{
    Row r(log);
    r.time(robot.time()).all(robot.q(), 6).all(out.tau, 6).all(out.x_r, 3).all(out.x_d, 3)
        << out.e_pos << out.e_rot;
    r.all(out.v_d, 3).all(out.force, 3) << out.sigma_min << out.mode << out.energy
        << out.port_work << out.dissipated;
    const Vec3 &fu = robot.hand_force(), &mu = robot.hand_moment();
    for (const Vec3 *v : {&fu, &mu, &out.moment, &out.w_d, &out.rot_d, &out.rot_r}) r.all(*v, 3);
    r.all(out.spin, 2);
}
#endif

struct Timing {
    double duration, dt_c, dt_p, stall_at, jitter_at;
    int substeps, log_every;
    int command_delay = 0;     // plant steps between a torque command and the plant
};

// The fixed-rate loop: controller every dt_c with zero-order hold, plant every dt_p.
template <class Ctrl, class Out, class Row>
int run_loop(const Timing &tm, Ctrl &controller, SimulatedPuma &robot, FILE *log, Row row,
             double kp, const torus_params *torus, TorusModel *torus_model = nullptr)
{
    const long ticks = std::lround(tm.duration / tm.dt_c);
    std::vector<double> ctrl_ns, plant_ns;   // sized once: the loop does not allocate
    // the percentiles come from the first MAX_TIMING_SAMPLES samples: bounded memory
    ctrl_ns.reserve(std::min(static_cast<size_t>(ticks), MAX_TIMING_SAMPLES));
    plant_ns.reserve(std::min(static_cast<size_t>(ticks) * static_cast<size_t>(tm.substeps),
                              MAX_TIMING_SAMPLES));
    SensorReading reading;
    Out out;
    std::string reason;
    double last_control = -tm.dt_c;
    Vec6 command = Vec6::Zero();
    bool pending = false;
    bool jittered = false;
    const long progress_every = std::max(1L, ticks / 100);
    const auto wall0 = std::chrono::steady_clock::now();
    long tick = 0;
    for (; tick < ticks; ++tick) {
        const double t = robot.time();
        const bool stalled = tm.stall_at >= 0 && t >= tm.stall_at;
        bool late = false;
        if (tm.jitter_at >= 0 && !jittered && t >= tm.jitter_at) late = jittered = true;
        if (!stalled && !late) {
            robot.read(reading);
            const auto c0 = std::chrono::steady_clock::now();
            controller.step(reading, t - last_control, out);   // nominal dt_c at tick 0
            const auto c1 = std::chrono::steady_clock::now();
            if (ctrl_ns.size() < ctrl_ns.capacity())
                ctrl_ns.push_back(std::chrono::duration<double, std::nano>(c1 - c0).count());
            last_control = t;
            if (out.stop) reason = out.reason;
            command = out.stop ? Vec6::Zero() : out.tau;
            pending = true;
        }
        const int n = late ? tm.substeps + static_cast<int>(std::lround(0.002 / tm.dt_p))
                           : tm.substeps;
        for (int k = 0; k < n; ++k) {
            if (pending && k == tm.command_delay) {   // the torques reach the plant
                robot.write(command);
                pending = false;
            }
            const auto p0 = std::chrono::steady_clock::now();
            robot.step(tm.dt_p);
            const auto p1 = std::chrono::steady_clock::now();
            if (plant_ns.size() < plant_ns.capacity())
                plant_ns.push_back(std::chrono::duration<double, std::nano>(p1 - p0).count());
        }
        if (!robot.q().allFinite() || !robot.qd().allFinite()) reason = "plant state is NaN or Inf";
        if (!robot.powered() && reason.empty()) reason = robot.trip_reason();
        if (tick % tm.log_every == 0 || !reason.empty()) {
            // (5.19) on the true state at this instant: 1/2 qd^T H qd + 1/2 kp e^2
            const double e = torus ? true_normal_error(robot, *torus, robot.model(), *torus_model) : 0.0;
            row(log, robot, out, robot.kinetic_energy() + 0.5 * kp * e * e);
        }
        if (tick % progress_every == 0)
            std::fprintf(stderr, "progress %.3f\n", static_cast<double>(tick) / ticks);
        if (!reason.empty()) break;
    }
    const double wall_s =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - wall0).count();
    std::fclose(log);
    std::fprintf(stderr, "progress 1.000\n");
    std::string why = reason;
    for (auto &c : why)
        if (c == '"' || c == '\\') c = '\'';
    std::printf("{\"status\": \"%s\", \"reason\": \"%s\", \"t_end\": %.6f, "
                "\"controller_ns_median\": %.1f, \"controller_ns_p99\": %.1f, "
                "\"plant_ns_median\": %.1f, \"wall_s\": %.3f, \"realtime_factor\": %.2f, "
                "\"steps\": %ld}\n",
                reason.empty() ? "ok" : "stopped", why.c_str(), robot.time(),
                percentile(ctrl_ns, 0.5), percentile(ctrl_ns, 0.99), percentile(plant_ns, 0.5),
                wall_s, robot.time() / wall_s, tick);
    return reason.empty() ? 0 : 3;
}

}  // namespace

int main(int argc, char **argv)
{
    bool realtime = false;
    int robot_port = -1;                  // -1: start hapgen_robot_sim
    for (int i = 2; i < argc; ++i) {
        if (std::string(argv[i]) == "--realtime") {
            realtime = true;
        } else if (std::string(argv[i]) == "--robot" && i + 1 < argc) {
            robot_port = static_cast<int>(std::strtol(argv[++i], nullptr, 10));
            if (robot_port <= 0 || robot_port > 65535) argc = 0;
        } else {
            argc = 0;
        }
    }
    if (argc < 2 || (robot_port > 0 && !realtime)) {    // --robot only means something in real time
        std::fprintf(stderr, "usage: %s CONFIG [--realtime [--robot PORT]]\n", argv[0]);
        return 2;
    }
    Config cfg;
    Timing tm;
    try {
        cfg.load(argv[1]);
        tm.duration = cfg.num("duration");
        const double rc = cfg.num("controller_rate"), rp = cfg.num("plant_rate");
        char buf[400];
        // range checks before any double -> integer conversion (which would be undefined)
        if (!(rc >= 1 && rc <= MAX_RATE && rp >= 1 && rp <= MAX_RATE &&
              rc == std::floor(rc) && rp == std::floor(rp))) {
            std::snprintf(buf, sizeof buf, "controller_rate and plant_rate must be integers "
                          "from 1 to %g Hz, got %s and %s", MAX_RATE,
                          cfg.str("controller_rate").c_str(), cfg.str("plant_rate").c_str());
            throw std::runtime_error(buf);
        }
        if (std::fmod(rp, rc) != 0.0)
            throw std::runtime_error("plant_rate (" + cfg.str("plant_rate") + " Hz) must be an "
                                     "integer multiple of controller_rate (" +
                                     cfg.str("controller_rate") + " Hz)");
        tm.substeps = static_cast<int>(rp / rc);
        if (!(tm.duration * rc >= 1.0 && tm.duration * rp <= MAX_PLANT_STEPS)) {
            std::snprintf(buf, sizeof buf, "duration (%s s) must be at least one controller "
                          "period (%g s) and at most %g plant steps (duration x plant_rate; "
                          "here %g s at %g Hz)", cfg.str("duration").c_str(), 1.0 / rc,
                          MAX_PLANT_STEPS, MAX_PLANT_STEPS / rp, rp);
            throw std::runtime_error(buf);
        }
        const double le = cfg.num("log_every");
        if (!(le >= 1 && le <= MAX_LOG_EVERY && le == std::floor(le)))
            throw std::runtime_error("log_every must be an integer from 1 to 1e9, got " +
                                     cfg.str("log_every"));
        if (tm.duration * rc / le > MAX_LOG_ROWS) {
            std::snprintf(buf, sizeof buf, "the log would have %.3g rows (duration x "
                          "controller_rate / log_every), more than %g: raise log_every",
                          tm.duration * rc / le, MAX_LOG_ROWS);
            throw std::runtime_error(buf);
        }
        tm.dt_c = 1.0 / rc;
        tm.dt_p = 1.0 / rp;
        tm.log_every = static_cast<int>(le);
        // plant.command_delay: the transport delay of the torques in simulated time (what
        // the wall-clock loop has: realtime.phase of a period plus the latency), < 1 period
        const double delay = cfg.num("plant.command_delay");
        if (!(delay >= 0 && delay < tm.dt_c))
            throw std::runtime_error("plant.command_delay must be >= 0 s and less than one "
                                     "controller period, got " + cfg.str("plant.command_delay"));
        tm.command_delay = static_cast<int>(std::lround(delay / tm.dt_p));
        tm.stall_at = cfg.num("fault.stall_at");
        tm.jitter_at = cfg.num("fault.jitter_at");
        const double digits = cfg.num("log_digits");
        if (!(digits >= 9 && digits <= 17 && digits == std::floor(digits)))
            throw std::runtime_error("log_digits must be an integer from 9 to 17, got " +
                                     cfg.str("log_digits"));
        log_digits = static_cast<int>(digits);
    } catch (const std::exception &e) {
        std::fprintf(stderr, "%s\n", e.what());
        return 2;
    }

    try {
        const auto q0v = cfg.vec("robot.q0", 6);
        Vec6 q0;
        for (int i = 0; i < 6; ++i) q0[i] = q0v[i];
        FILE *log = nullptr;
        auto open_log = [&]() {
            log = std::fopen(cfg.str("log").c_str(), "w");
            if (!log) throw std::runtime_error("cannot write the log " + cfg.str("log"));
        };
        if (cfg.str("display") == "dumbbell") {
#ifdef HAPGEN_ADMITTANCE
            AdmittanceController controller(cfg, q0);
            torus_params tp = TORUS_PARAMS_DEFAULT;     // the hand's target modes need one
            SimulatedUser user(cfg, tp);
            const Pose p0 = pose(PUMA560_PARAMS_DEFAULT, q0);
            user.set_grip(p0.x, p0.R);                   // the hand holds the handle's start pose
            SimulatedPuma robot(cfg, user, q0);
            open_log();
            dumbbell_header(log);
            if (realtime)
                return rt::run_realtime<AdmittanceController, AdmittanceOutput>(
                    cfg, argv[1], robot_port, tm.duration, tm.dt_c, tm.log_every, controller,
                    log, dumbbell_row<link::PlantTruth>,
                    [](const link::PlantTruth &) { return 0.0; });
            return run_loop<AdmittanceController, AdmittanceOutput>(
                tm, controller, robot, log, dumbbell_row<SimulatedPuma>, 0.0, nullptr);
#else
            throw std::runtime_error("display = dumbbell needs hapgen_admittance (this is "
                                     "hapgen_servo, built without the dumbbell)");
#endif
        }
        Controller controller(cfg, q0);
        SimulatedUser user(cfg, controller.torus());
        SimulatedPuma robot(cfg, user, q0);
        const auto log_torus = make_torus_model(cfg);   // the log's (5.19), its own instance
        const auto log_puma = make_puma_model(cfg);     // the real-time log's forward kinematics
        open_log();
        torus_header(log);
        if (realtime) {
            const double kp = cfg.num("gains.kp");
            const torus_params tp = controller.torus();
            PumaModel *puma = log_puma.get();
            TorusModel *torus = log_torus.get();
            return rt::run_realtime<Controller, ControlOutput>(
                cfg, argv[1], robot_port, tm.duration, tm.dt_c, tm.log_every, controller, log,
                torus_row<link::PlantTruth>, [kp, tp, puma, torus](const link::PlantTruth &truth) {
                    const double e = true_normal_error(truth, tp, *puma, *torus);
                    return truth.kinetic_energy() + 0.5 * kp * e * e;
                });
        }
        return run_loop<Controller, ControlOutput>(tm, controller, robot, log,
                                                   torus_row<SimulatedPuma>,
                                                   cfg.num("gains.kp"), &controller.torus(),
                                                   log_torus.get());
    } catch (const std::exception &e) {
        std::fprintf(stderr, "%s\n", e.what());
        return 2;
    }
}
