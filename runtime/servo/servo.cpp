// Plant, user, controller and safety monitors of the servo loop; see servo.hpp.
#include "servo.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <limits>
#include <sstream>
#include <stdexcept>

namespace servo {

// -- configuration ------------------------------------------------------------------------

static const std::map<std::string, std::string> DEFAULTS = {
    {"duration", "10"}, {"controller_rate", "1000"}, {"plant_rate", "10000"},
    {"log", "servo.csv"}, {"log_every", "1"}, {"seed", "1"}, {"display", "torus"},
    {"torus.L1", "0.2"}, {"torus.L2", "0.08"}, {"torus.theta_start", "0 0"},
    {"torus.offset", "0"},
    {"gains.kp", "5000"}, {"gains.kd", "100"}, {"gains.kp_orient", "50"},
    {"gains.kd_orient", "2"},
    {"robot.q0", "0 -1.0 0.45 0 1.1 0"},
    {"robot.torque_limit", "97.6 186.4 89.4 24.2 20.1 21.3"},
    {"robot.joint_lower", "-2.79 -3.93 -0.79 -1.92 -1.75 -4.64"},
    {"robot.joint_upper", "2.79 0.79 3.93 2.97 1.75 4.64"},
    {"robot.encoder_resolution", "1e-5"}, {"robot.friction_comp_velocity", "0.001"},
    {"robot.friction_comp_mode", "stick"},
    {"ft.noise_force", "0.1"}, {"ft.noise_torque", "0.005"},
    {"ft.limit", "133 133 266 11.3 11.3 11.3"}, {"ft.cutoff", "30"},
    {"velocity.cutoff", "200"},
    {"user.mode", "hand"}, {"user.hand_k", "300"}, {"user.hand_d", "20"},
    {"user.normal_push", "0"}, {"user.path", "circle"}, {"user.circle_center", "0 0"},
    {"user.circle_radius", "0.3 0.5"}, {"user.circle_period", "5"}, {"user.waypoints", ""},
    {"user.script", ""}, {"user.script_moment", ""}, {"user.grip_path", ""},
    {"user.hand_k_rot", "2"}, {"user.hand_d_rot", "0.05"},
    {"shift.n", "12"}, {"shift.gate", "0.25"}, {"shift.channel", "0.06"},
    {"shift.travel", "0.35"}, {"shift.k_wall", "20000"}, {"shift.d_wall", "100"},
    {"shift.detent", "8"}, {"shift.detent_at", "0.25"}, {"shift.push", "2"},
    {"shift.push_threshold", "3"},
    {"safety.jitter_limit", "0.0005"}, {"safety.watchdog", "0.005"},
    {"safety.passivity_limit", "0.5"}, {"safety.saturation_window", "0.2"},
    {"safety.saturation_fraction", "0.5"}, {"safety.chatter_window", "0.5"},
    {"safety.chatter_rate", "10"}, {"dumbbell.integrator", "rk4"},
    {"dumbbell.wheels", "free"},
    {"admittance.min_mass_1kHz", "0.0076"}, {"admittance.min_inertia_1kHz", "7.6e-5"},
    {"fault.nan_sensor_at", "-1"}, {"fault.stall_at", "-1"}, {"fault.ft_overrange_at", "-1"},
    {"fault.jitter_at", "-1"},
    // --realtime (realtime_loop.hpp, robot_link.hpp, hapgen_robot_sim)
    {"realtime.sample_timeout", "0.005"}, {"realtime.max_lost", "2"},
    {"realtime.peer_timeout", "0.5"}, {"realtime.phase", "0.25"},
    {"realtime.timing_log", "timing.csv"},
    {"plant.command_delay", "0"},
    {"fault.drop_samples_at", "-1"}, {"fault.drop_samples", "1"},
    {"fault.delay_samples_at", "-1"}, {"fault.delay_samples_by", "0"},
    {"fault.jitter_by", "0.002"},   // s: how late the --realtime loop's fault.jitter_at tick is
    // the admittance display of the dumbbell (hapgen_admittance, 4.1 and 7.1)
    {"dumbbell.m_D", "8"}, {"dumbbell.m_w1", "1"}, {"dumbbell.m_w2", "1"},
    {"dumbbell.r", "0.02"}, {"dumbbell.R", "0.06"}, {"dumbbell.L", "0.3"},
    {"dumbbell.g", "0"}, {"dumbbell.surface", "none"}, {"dumbbell.z_s", "-0.3"},
    {"dumbbell.angle_box", "1.0"}, {"dumbbell.k_angle_box", "5"}, {"dumbbell.d_angle_box", "0.5"},
    {"dumbbell.box", "0.15"}, {"dumbbell.k_box", "2000"}, {"dumbbell.d_box", "300"},
    {"admittance.kp", "400"}, {"admittance.kv", "40"}, {"admittance.kc", "50"},
    {"admittance.dls_eps", "0.05"}, {"admittance.dls_lambda", "0.05"},
    // the model-call seam (backends.hpp): c | casadi_c | casadi per model; where the
    // .casadi Functions are (empty: this build's casadi/<model>, expanded from generated/)
    {"backend.puma560", "c"}, {"backend.torus", "c"}, {"backend.dumbbell", "c"},
    {"backend.casadi_dir", ""},
    {"log_digits", "9"},     // significant digits of the CSV log (9..17)
    {"plant_trace", ""},     // file for the plant's inputs per step (SimulatedPuma), "" off
};

Config::Config() : values_(DEFAULTS) {}

void Config::load(const std::string &path)
{
    std::ifstream in(path);
    if (!in) throw std::runtime_error("cannot open config file " + path);
    std::string line;
    int number = 0;
    while (std::getline(in, line)) {
        ++number;
        const auto hash = line.find('#');
        if (hash != std::string::npos) line.erase(hash);
        const auto eq = line.find('=');
        auto trim = [](std::string s) {
            const auto b = s.find_first_not_of(" \t\r"), e = s.find_last_not_of(" \t\r");
            return b == std::string::npos ? std::string() : s.substr(b, e - b + 1);
        };
        if (trim(line).empty()) continue;
        if (eq == std::string::npos)
            throw std::runtime_error(path + ":" + std::to_string(number) +
                                     ": expected 'key = value'");
        const std::string key = trim(line.substr(0, eq));
        if (!DEFAULTS.count(key)) throw std::runtime_error("unknown config key: " + key);
        values_[key] = trim(line.substr(eq + 1));
    }
}

std::vector<double> Config::list(const std::string &key) const
{
    std::istringstream s(values_.at(key));
    std::vector<double> out;
    std::string tok;
    while (s >> tok) {
        char *end = nullptr;
        const double v = std::strtod(tok.c_str(), &end);
        if (*end) throw std::runtime_error("config key " + key + ": '" + tok + "' is not a number");
        out.push_back(v);
    }
    return out;
}

std::vector<double> Config::vec(const std::string &key, size_t n) const
{
    auto v = list(key);
    if (v.size() != n)
        throw std::runtime_error("config key " + key + " needs " + std::to_string(n) +
                                 " numbers, got " + std::to_string(v.size()));
    return v;
}

double Config::num(const std::string &key) const { return vec(key, 1)[0]; }

std::string Config::str(const std::string &key) const { return values_.at(key); }

Vec6 vec6(const Config &c, const std::string &key)
{
    const auto v = c.vec(key, 6);
    Vec6 out;
    for (int i = 0; i < 6; ++i) out[i] = v[i];
    return out;
}

// -- helpers --------------------------------------------------------------------------------

void check(int status, const char *what, const char *(*message)(int))
{
    if (status != 0)
        throw std::runtime_error(std::string(what) + " returned status " +
                                 std::to_string(status) +
                                 (message ? std::string(": ") + message(status) : std::string()));
}

std::string format_g(double v)
{
    char buf[32];
    std::snprintf(buf, sizeof buf, "%g", v);
    return buf;
}

// The control torque's direction: low-passed at CMD_CUTOFF [Hz] (a count toggling at rest
// spikes the damping term for one sample) and smoothed over CMD_SCALE [N m].
static constexpr double CMD_CUTOFF = 20.0, CMD_SCALE = 1.0, SPEED_CUTOFF = 10.0,
                        CMD_DEADBAND = 0.5;

static FrictionCompensator::Mode friction_comp_mode(const Config &cfg, bool force_speed)
{
    const std::string mode = cfg.str("robot.friction_comp_mode");
    if (mode != "speed" && mode != "resolution" && mode != "stick")
        throw std::runtime_error("config key robot.friction_comp_mode must be stick, speed or "
                                 "resolution, got " + mode);
    if (force_speed || mode == "speed") return FrictionCompensator::Mode::speed;
    return mode == "stick" ? FrictionCompensator::Mode::stick
                           : FrictionCompensator::Mode::resolution;
}

FrictionCompensator::FrictionCompensator(const Config &cfg, bool force_speed)
    : puma_(make_puma_model(cfg)), p_(PUMA560_PARAMS_DEFAULT),
      deadband_(cfg.num("robot.encoder_resolution") * cfg.num("controller_rate")),
      a_cmd_(1.0 - std::exp(-2.0 * M_PI * CMD_CUTOFF / cfg.num("controller_rate"))),
      a_speed_(1.0 - std::exp(-2.0 * M_PI * SPEED_CUTOFF / cfg.num("controller_rate"))),
      mode_(friction_comp_mode(cfg, force_speed))
{
    p_.v_s = friction_comp_velocity(cfg);
}

Vec6 FrictionCompensator::torque(const Vec6 &qd_est, const Vec6 &tau_cmd)
{
    Vec6 f;
    if (mode_ != Mode::resolution)
        check(puma_->friction(&p_, qd_est.data(), f.data()), "puma560_friction",
              puma560_status_message);
    if (mode_ == Mode::speed) return f;
    cmd_f_ += a_cmd_ * (tau_cmd - cmd_f_);
    if (mode_ == Mode::stick) {
        // resolved motion (the estimate at or beyond one count per period): the APPENDIX law;
        // inside the stick band, where a count toggling at rest would flip it, the Coulomb
        // level in the direction of the drive, which does not toggle with the counts
        Vec6 out;
        for (int i = 0; i < 6; ++i)
            out[i] = std::fabs(qd_est[i]) >= deadband_ ? f[i] : drive_coulomb(i);
        return out;
    }
    speed_f_ += a_speed_ * (qd_est.cwiseAbs() - speed_f_);
    Vec6 v, inside;
    for (int i = 0; i < 6; ++i) {
        const double a = std::fabs(qd_est[i]) - deadband_;
        v[i] = a > 0.0 ? std::copysign(a, qd_est[i]) : 0.0;
        // faded by the low-passed speed: a single count toggling at rest moves it by ~0.1
        inside[i] = std::max(0.0, 1.0 - speed_f_[i] / deadband_);
    }
    check(puma_->friction(&p_, v.data(), f.data()), "puma560_friction", puma560_status_message);
    Vec6 out;
    for (int i = 0; i < 6; ++i) out[i] = f[i] + inside[i] * drive_coulomb(i);
    return out;
}

double FrictionCompensator::drive_coulomb(int i) const
{
    const double tc_pos[6] = {p_.Tc_pos_1, p_.Tc_pos_2, p_.Tc_pos_3, p_.Tc_pos_4, p_.Tc_pos_5,
                              p_.Tc_pos_6};
    const double tc_neg[6] = {p_.Tc_neg_1, p_.Tc_neg_2, p_.Tc_neg_3, p_.Tc_neg_4, p_.Tc_neg_5,
                              p_.Tc_neg_6};
    const double c = std::max(0.0, std::fabs(cmd_f_[i]) - CMD_DEADBAND);
    const double d = std::copysign(std::tanh(c / CMD_SCALE), cmd_f_[i]);   // the drive's push
    return (d >= 0 ? tc_pos[i] : -tc_neg[i]) * d;
}

// -- torque saturation and chatter monitor ----------------------------------------------------

static double positive_key(const Config &cfg, const char *key, double upper)
{
    const double v = cfg.num(key);
    if (!(v > 0.0 && v <= upper))
        throw std::runtime_error(std::string("config key ") + key + " must be > 0 and <= " +
                                 std::to_string(upper) + ", got " + cfg.str(key));
    return v;
}

TorqueMonitor::TorqueMonitor(const Config &cfg, const Vec6 &limit)
    : limit_(limit), period_(1.0 / cfg.num("controller_rate")),
      fraction_(positive_key(cfg, "safety.saturation_fraction", 1.0)),
      window_s_(positive_key(cfg, "safety.saturation_window", 10.0)),
      chatter_rate_(positive_key(cfg, "safety.chatter_rate", 1e6)),
      chatter_s_(positive_key(cfg, "safety.chatter_window", 10.0))
{
    // at least one tick each; the windows are <= 10 s, the rate <= MAX_RATE: bounded size
    sat_ring_.assign(static_cast<size_t>(std::max(1.0, std::round(window_s_ / period_))), 0);
    flip_ring_.assign(static_cast<size_t>(std::max(1.0, std::round(chatter_s_ / period_))), 0);
}

bool TorqueMonitor::update(const Vec6 &tau, std::string &reason)
{
    unsigned char sat = 0, flip = 0;
    for (int j = 0; j < 6; ++j) {
        const int side = tau[j] >= limit_[j] ? 1 : tau[j] <= -limit_[j] ? -1 : 0;
        if (!side) continue;
        sat |= 1u << j;
        if (last_side_[j] == -side) flip |= 1u << j;    // from one limit to the other
        last_side_[j] = side;
    }
    // sliding windows: drop the oldest tick's bits, add this tick's
    for (int j = 0; j < 6; ++j) {
        sat_count_[j] += ((sat >> j) & 1) - ((sat_ring_[sat_pos_] >> j) & 1);
        flip_count_[j] += ((flip >> j) & 1) - ((flip_ring_[flip_pos_] >> j) & 1);
    }
    sat_ring_[sat_pos_] = sat;
    flip_ring_[flip_pos_] = flip;
    sat_pos_ = (sat_pos_ + 1) % sat_ring_.size();
    flip_pos_ = (flip_pos_ + 1) % flip_ring_.size();
    const double sat_allowed = fraction_ * static_cast<double>(sat_ring_.size());
    const double flips_allowed = chatter_rate_ * chatter_s_;
    for (int j = 0; j < 6; ++j) {
        char buf[320];
        if (flip_count_[j] > flips_allowed) {
            std::snprintf(buf, sizeof buf, "torque chatter: joint %d reversed between its "
                          "limits (+-%g N m) %d times in the last %g s (safety.chatter_rate "
                          "%g /s over safety.chatter_window %g s)", j + 1, limit_[j],
                          flip_count_[j], chatter_s_, chatter_rate_, chatter_s_);
            reason = buf;
            return false;
        }
        if (sat_count_[j] > sat_allowed) {
            std::snprintf(buf, sizeof buf, "torque saturation: joint %d at its limit (%g N m) "
                          "for %.3f s of the last %g s (safety.saturation_fraction %g of "
                          "safety.saturation_window %g s)", j + 1, limit_[j],
                          sat_count_[j] * period_, window_s_, fraction_, window_s_);
            reason = buf;
            return false;
        }
    }
    return true;
}

Pose pose(const puma560_params &p, const Vec6 &q) { return pose(our_puma(), p, q); }

Pose pose(PumaModel &model, const puma560_params &p, const Vec6 &q)
{
    double T[16], J[36];
    Pose out;
    check(model.pose(&p, q.data(), T, J), "puma560_pose", puma560_status_message);
    for (int i = 0; i < 3; ++i) {
        out.x[i] = T[4 * i + 3];
        for (int j = 0; j < 3; ++j) out.R(i, j) = T[4 * i + j];
    }
    out.J = Eigen::Map<const RowMat6>(J);
    return out;
}

static Eigen::Vector2d interpolate2(const std::vector<double> &triples, double t)
{
    // triples (a, b, t_k): linear in between, held outside
    const size_t n = triples.size() / 3;
    if (n == 0) return Eigen::Vector2d::Zero();
    if (t <= triples[2]) return {triples[0], triples[1]};
    for (size_t k = 1; k < n; ++k) {
        const double t0 = triples[3 * (k - 1) + 2], t1 = triples[3 * k + 2];
        if (t <= t1) {
            const double s = (t - t0) / (t1 - t0);
            return {triples[3 * (k - 1)] + s * (triples[3 * k] - triples[3 * (k - 1)]),
                    triples[3 * (k - 1) + 1] + s * (triples[3 * k + 1] - triples[3 * (k - 1) + 1])};
        }
    }
    return {triples[3 * (n - 1)], triples[3 * (n - 1) + 1]};
}

static Vec3 torus_point(TorusModel &model, const torus_params &tp, const Eigen::Vector2d &theta)
{
    double e[3];
    check(model.position(&tp, theta.data(), e), "torus_position", torus_status_message);
    return {e[0], e[1], e[2]};
}

static Mat3 torus_frame(TorusModel &model, const torus_params &tp, const Eigen::Vector2d &theta)
{
    double r[9];
    check(model.frame(&tp, theta.data(), r), "torus_frame", torus_status_message);
    return Eigen::Map<const RowMat3>(r);
}

// The torus placed so that E(theta_start) + offset k2 is the handle position at q0.
static torus_params place_torus(const Config &cfg, const Vec6 &q0, PumaModel &puma,
                                TorusModel &torus)
{
    torus_params tp = TORUS_PARAMS_DEFAULT;
    tp.L1 = cfg.num("torus.L1");
    tp.L2 = cfg.num("torus.L2");
    tp.x_C = tp.y_C = tp.z_C = 0.0;
    puma560_params pp = PUMA560_PARAMS_DEFAULT;
    const auto ts = cfg.vec("torus.theta_start", 2);
    const Eigen::Vector2d th(ts[0], ts[1]);
    const Vec3 x0 = pose(puma, pp, q0).x;
    const Vec3 c = x0 - torus_point(torus, tp, th) -
                   cfg.num("torus.offset") * torus_frame(torus, tp, th).col(2);
    tp.x_C = c[0];
    tp.y_C = c[1];
    tp.z_C = c[2];
    return tp;
}

double friction_comp_velocity(const Config &cfg)
{
    const double v = cfg.num("robot.friction_comp_velocity");
    if (!(v > 0.0) || !std::isfinite(v))
        throw std::runtime_error("config key robot.friction_comp_velocity must be > 0 (rad/s)");
    return v;
}

// -- the simulated user ---------------------------------------------------------------------

SimulatedUser::SimulatedUser(const Config &cfg, const torus_params &torus)
    : torus_model_(make_torus_model(cfg)), k_(cfg.num("user.hand_k")),
      d_(cfg.num("user.hand_d")), normal_push_(cfg.num("user.normal_push")),
      k_rot_(cfg.num("user.hand_k_rot")), d_rot_(cfg.num("user.hand_d_rot")),
      period_(cfg.num("user.circle_period")), waypoints_(cfg.list("user.waypoints")),
      script_(cfg.list("user.script")), script_moment_(cfg.list("user.script_moment")),
      grip_path_(cfg.list("user.grip_path")), torus_(torus)
{
    const auto c = cfg.vec("user.circle_center", 2), r = cfg.vec("user.circle_radius", 2);
    centre_ = {c[0], c[1]};
    radius_ = {r[0], r[1]};
    const std::string mode = cfg.str("user.mode"), path = cfg.str("user.path");
    if (mode == "none") mode_ = Mode::none;
    else if (mode == "hand") mode_ = Mode::hand;
    else if (mode == "script") mode_ = Mode::script;
    else if (mode == "grip") mode_ = Mode::grip;
    else throw std::runtime_error("config key user.mode must be none, hand, script or grip");
    if (path != "circle" && path != "waypoints")
        throw std::runtime_error("config key user.path must be circle or waypoints");
    waypoints_path_ = path == "waypoints";
    if (waypoints_.size() % 3) throw std::runtime_error("user.waypoints needs triples");
    if (script_.size() % 4) throw std::runtime_error("user.script needs quadruples");
    if (script_moment_.size() % 4)
        throw std::runtime_error("user.script_moment needs quadruples");
    if (grip_path_.size() % 4)
        throw std::runtime_error("user.grip_path needs quadruples (t s, dx m, dy m, dz m)");
    for (const char *key : {"user.hand_k", "user.hand_d", "user.hand_k_rot", "user.hand_d_rot"})
        if (!(cfg.num(key) >= 0.0))
            throw std::runtime_error(std::string("config key ") + key + " must be >= 0");
}

void SimulatedUser::set_grip(const Vec3 &x0, const Mat3 &R0)
{
    grip_x0_ = x0;
    grip_R0_ = R0;
}

Eigen::Vector2d SimulatedUser::target_theta(double t) const
{
    if (waypoints_path_) return interpolate2(waypoints_, t);
    const double w = 2.0 * M_PI / period_;
    // starts at the centre: a loop through (c1 + r1 sin wt, c2 + r2 (1 - cos wt)) / 2-ish
    return {centre_[0] + radius_[0] * std::sin(w * t),
            centre_[1] + 0.5 * radius_[1] * (1.0 - std::cos(w * t))};
}

Vec3 SimulatedUser::target(double t) const
{
    return torus_point(*torus_model_, torus_, target_theta(t));
}

// Quadruples (t, a, b, c): linear in between, held outside.
static Vec3 profile(const std::vector<double> &q, double t)
{
    const size_t n = q.size() / 4;
    if (n == 0) return Vec3::Zero();
    auto row = [&](size_t k) { return Vec3(q[4 * k + 1], q[4 * k + 2], q[4 * k + 3]); };
    if (t <= q[0]) return row(0);
    for (size_t k = 1; k < n; ++k)
        if (t <= q[4 * k]) {
            const double s = (t - q[4 * (k - 1)]) / (q[4 * k] - q[4 * (k - 1)]);
            return row(k - 1) + s * (row(k) - row(k - 1));
        }
    return row(n - 1);
}

Vec3 SimulatedUser::grip_point(double t) const { return grip_x0_ + profile(grip_path_, t); }

Vec3 SimulatedUser::moment(double t, const Mat3 &R, const Vec3 &w) const
{
    if (mode_ == Mode::script) return profile(script_moment_, t);
    if (mode_ != Mode::grip) return Vec3::Zero();
    const Eigen::AngleAxisd aa(grip_R0_ * R.transpose());     // rotation from R to R0
    return k_rot_ * aa.angle() * aa.axis() - d_rot_ * w + profile(script_moment_, t);
}

Vec3 SimulatedUser::force(double t, const Vec3 &x, const Vec3 &v) const
{
    if (mode_ == Mode::none) return Vec3::Zero();
    if (mode_ == Mode::script) return profile(script_, t);
    if (mode_ == Mode::grip) {
        const double h = 1e-4;
        const Vec3 vg = (grip_point(t + h) - grip_point(t - h)) / (2 * h);
        return k_ * (grip_point(t) - x) + d_ * (vg - v) + profile(script_, t);
    }
    const double h = 1e-4;
    const Vec3 xt = target(t), vt = (target(t + h) - target(t - h)) / (2 * h);
    Vec3 f = k_ * (xt - x) + d_ * (vt - v);
    if (normal_push_ != 0.0) {
        double theta[2], xvd[3], Rv[9], S[36], Je[36];
        if (torus_model_->impedance_terms(&torus_, x.data(), theta, xvd, Rv, S, Je) == 0)
            f += normal_push_ * Eigen::Map<const RowMat3>(Rv).col(2);
    }
    return f;
}

// -- the simulated PUMA ---------------------------------------------------------------------

SimulatedPuma::SimulatedPuma(const Config &cfg, const SimulatedUser &user, const Vec6 &q0)
    : puma_(make_puma_model(cfg)), p_(PUMA560_PARAMS_DEFAULT), user_(user), q_(q0), qd_(Vec6::Zero()), tau_(Vec6::Zero()),
      F_r_(Vec6::Zero()), watchdog_(cfg.num("safety.watchdog")),
      enc_res_(cfg.num("robot.encoder_resolution")), ft_limit_(vec6(cfg, "ft.limit")),
      noise_f_(cfg.num("ft.noise_force")), noise_m_(cfg.num("ft.noise_torque")),
      nan_at_(cfg.num("fault.nan_sensor_at")), ft_over_at_(cfg.num("fault.ft_overrange_at")),
      rng_(static_cast<unsigned long>(cfg.num("seed")))
{
    const std::string trace = cfg.str("plant_trace");
    if (!trace.empty() && !(trace_ = std::fopen(trace.c_str(), "wb")))
        throw std::runtime_error("config key plant_trace: cannot write " + trace);
}

SimulatedPuma::~SimulatedPuma()
{
    if (trace_) std::fclose(trace_);
}

void SimulatedPuma::derivative(const Vec6 &q, const Vec6 &qd, Vec6 &qdd) const
{
    // (3.5): H qdd + C qd + f + g = tau - J_r^T F_r, F_r the wrench the flange exerts on
    // the hand (minus the hand's wrench on the handle), flange frame
    check(puma_->forward_dynamics(&p_, q.data(), qd.data(), tau_.data(), F_r_.data(),
                                  qdd.data()), "puma560_forward_dynamics",
          puma560_status_message);
}

void SimulatedPuma::update_hand()
{
    const Pose ps = pose(*puma_, p_, q_);
    const Vec6 twist = ps.J * qd_;                       // flange frame
    f_hand_ = user_.force(t_, ps.x, ps.R * twist.head<3>());
    m_hand_ = user_.moment(t_, ps.R, ps.R * twist.tail<3>());
    F_r_.head<3>() = -(ps.R.transpose() * f_hand_);
    F_r_.tail<3>() = -(ps.R.transpose() * m_hand_);
}

void SimulatedPuma::step(double dt)
{
    if (faulted_) return;
    try {
        step_rk4(dt);
    } catch (const std::exception &e) {
        // the plant model refused its inputs (e.g. a hand force of 1e9 N, beyond anything
        // the arm could carry): the simulation cannot go on; stop, naming the cause, with
        // the state at its last valid value
        faulted_ = true;
        powered_ = false;
        char buf[200];
        std::snprintf(buf, sizeof buf, " (the hand's force %.3g N, moment %.3g N m on the "
                      "handle; the transducer's range is %g N, %g N m)", f_hand_.norm(),
                      m_hand_.norm(), ft_limit_.head<3>().maxCoeff(),
                      ft_limit_.tail<3>().maxCoeff());
        trip_ = std::string("plant simulation stopped: ") + e.what() + buf;
    }
}

void SimulatedPuma::step_rk4(double dt)
{
    update_hand();                                       // held over the plant step
    if (powered_ && t_ - last_write_ > watchdog_) {
        powered_ = false;
        trip_ = "watchdog: no torque command for " + std::to_string(t_ - last_write_) + " s";
    }
    if (!powered_) tau_.setZero();
    if (trace_) {
        std::fwrite(tau_.data(), sizeof(double), 6, trace_);
        std::fwrite(F_r_.data(), sizeof(double), 6, trace_);
    }
    Vec6 k1q = qd_, k1v, k2q, k2v, k3q, k3v, k4q, k4v;
    derivative(q_, qd_, k1v);
    k2q = qd_ + 0.5 * dt * k1v;
    derivative(q_ + 0.5 * dt * k1q, k2q, k2v);
    k3q = qd_ + 0.5 * dt * k2v;
    derivative(q_ + 0.5 * dt * k2q, k3q, k3v);
    k4q = qd_ + dt * k3v;
    derivative(q_ + dt * k3q, k4q, k4v);
    q_ += dt / 6.0 * (k1q + 2 * k2q + 2 * k3q + k4q);
    qd_ += dt / 6.0 * (k1v + 2 * k2v + 2 * k3v + k4v);
    t_ += dt;
}

void SimulatedPuma::read(SensorReading &out)
{
    std::normal_distribution<double> nf(0.0, noise_f_), nm(0.0, noise_m_);
    out.t = t_;
    for (int i = 0; i < 6; ++i) out.q_encoder[i] = std::round(q_[i] / enc_res_) * enc_res_;
    if (nan_at_ >= 0 && t_ >= nan_at_) out.q_encoder[0] = std::numeric_limits<double>::quiet_NaN();
    const Pose ps = pose(*puma_, p_, q_);
    out.ft.head<3>() = ps.R.transpose() * f_hand_;
    out.ft.tail<3>() = ps.R.transpose() * m_hand_;       // base -> flange
    for (int i = 0; i < 3; ++i) out.ft[i] += nf(rng_);
    for (int i = 3; i < 6; ++i) out.ft[i] += nm(rng_);
    if (ft_over_at_ >= 0 && t_ >= ft_over_at_) out.ft[2] = 2.0 * ft_limit_[2];
    for (int i = 0; i < 6; ++i)             // the transducer saturates at its range
        out.ft[i] = std::max(-ft_limit_[i], std::min(ft_limit_[i], out.ft[i]));
}

void SimulatedPuma::write(const Vec6 &tau)
{
    if (!powered_) return;
    tau_ = tau;
    last_write_ = t_;
}

double SimulatedPuma::kinetic_energy() const
{
    double H[36];
    check(puma_->inertia(&p_, q_.data(), H), "puma560_inertia", puma560_status_message);
    return 0.5 * qd_.dot(Eigen::Map<const RowMat6>(H) * qd_);
}

// -- the controller ---------------------------------------------------------------------------

Controller::Controller(const Config &cfg, const Vec6 &q0)
    : puma_(make_puma_model(cfg)), torus_(make_torus_model(cfg)), pp_(PUMA560_PARAMS_DEFAULT),
      tp_(place_torus(cfg, q0, *puma_, *torus_)), kp_(cfg.num("gains.kp")),
      kd_(cfg.num("gains.kd")), kpo_(cfg.num("gains.kp_orient")),
      kdo_(cfg.num("gains.kd_orient")), period_(1.0 / cfg.num("controller_rate")),
      jitter_limit_(cfg.num("safety.jitter_limit")), shift_(cfg.str("display") == "shift"),
      n_(cfg.num("shift.n")), gate_(cfg.num("shift.gate")), channel_(cfg.num("shift.channel")),
      travel_(cfg.num("shift.travel")), k_wall_(cfg.num("shift.k_wall")),
      d_wall_(cfg.num("shift.d_wall")), detent_(cfg.num("shift.detent")),
      detent_at_(cfg.num("shift.detent_at")), push_(cfg.num("shift.push")),
      push_threshold_(cfg.num("shift.push_threshold")),
      tau_limit_(vec6(cfg, "robot.torque_limit")), q_lower_(vec6(cfg, "robot.joint_lower")),
      q_upper_(vec6(cfg, "robot.joint_upper")), ft_limit_(vec6(cfg, "ft.limit")),
      friction_(cfg), torque_monitor_(cfg, tau_limit_)
{
    const std::string display = cfg.str("display");
    if (display != "torus" && display != "shift")
        throw std::runtime_error("config key display must be torus, shift or dumbbell");
    if (shift_ && !(std::isfinite(n_) && n_ >= 2.0))
        throw std::runtime_error("config key shift.n (the Lame exponent) must be finite and "
                                 ">= 2, got " + cfg.str("shift.n"));
    a_ft_ = 1.0 - std::exp(-2.0 * M_PI * cfg.num("ft.cutoff") * period_);
    a_vel_ = 1.0 - std::exp(-2.0 * M_PI * cfg.num("velocity.cutoff") * period_);
    // the handle's orientation relative to the virtual end point frame, kept constant
    const Pose ps = pose(*puma_, pp_, q0);
    double theta[2], xvd[3], Rv[9], S[36], Je[36];
    const int st = torus_->impedance_terms(&tp_, ps.x.data(), theta, xvd, Rv, S, Je);
    if (st != TORUS_OK)
        throw std::runtime_error(std::string("the handle's start pose has no nearest torus "
                                             "point: ") + torus_status_message(st) +
                                 " (move it with torus.offset or robot.q0)");
    R_offset_ = Eigen::Map<const RowMat3>(Rv).transpose() * ps.R;
    q_prev_ = q0;
    qd_est_.setZero();
    ft_f_.setZero();
}

static bool finite(const Vec6 &v) { return v.allFinite(); }

void Controller::step(const SensorReading &in, double dt, ControlOutput &out)
{
    out.stop = false;
    out.reason.clear();
    out.wall = false;
    auto stop = [&](const std::string &why) {
        out.stop = true;
        out.reason = why;
        out.tau.setZero();
    };
    // -- input monitors (6.4) --
    if (!finite(in.q_encoder) || !finite(in.ft)) return stop("sensor reading is NaN or Inf");
    // the first sample too: the loop's schedule starts at t = 0 (dt is measured from -period)
    if (!(std::fabs(dt - period_) <= jitter_limit_))
        return stop("sample-period jitter: period " + std::to_string(dt) + " s, nominal " +
                    std::to_string(period_) + " s");
    for (int i = 0; i < 6; ++i) {
        if (std::fabs(in.ft[i]) >= ft_limit_[i])
            return stop("force/torque transducer at its range on axis " + std::to_string(i + 1) +
                        " (" + format_g(ft_limit_[i]) + (i < 3 ? " N" : " N m") +
                        ", ft.limit): the user's wrench is beyond what it measures");
        if (in.q_encoder[i] < q_lower_[i] || in.q_encoder[i] > q_upper_[i])
            return stop("joint " + std::to_string(i + 1) + " outside its limits");
    }
    // -- velocity by differentiation, first-order filters (6.2, 6.3) --
    const Vec6 &q = in.q_encoder;
    if (!first_) qd_est_ += a_vel_ * ((q - q_prev_) / dt - qd_est_);
    q_prev_ = q;
    ft_f_ += (first_ ? 1.0 : a_ft_) * (in.ft - ft_f_);
    first_ = false;

    // -- the virtual manipulator: nearest point, errors, filtered force (5.9)-(5.13) --
    const Pose ps = pose(*puma_, pp_, q);
    double theta[2], xvd[3], Rv_[9], S_[36], Je_[36];
    const int st = torus_->impedance_terms(&tp_, ps.x.data(), theta, xvd, Rv_, S_, Je_);
    if (st != TORUS_OK) return stop(std::string("torus: ") + torus_status_message(st));
    const Mat3 R_v = Eigen::Map<const RowMat3>(Rv_);
    const Mat6 S = Eigen::Map<const RowMat6>(S_), J_e = Eigen::Map<const RowMat6>(Je_);
    const Vec3 x_vd(xvd[0], xvd[1], xvd[2]);
    Mat6 rot_rv = Mat6::Zero();                     // blkdiag(R_v^T R_r): flange -> D
    rot_rv.topLeftCorner<3, 3>() = rot_rv.bottomRightCorner<3, 3>() = R_v.transpose() * ps.R;
    Vec6 De = Vec6::Zero();
    De.head<3>() = R_v.transpose() * (x_vd - ps.x);
    const Vec6 twist_r = ps.J * qd_est_;            // flange frame
    const Vec6 De_dot = J_e * (rot_rv * twist_r);   // (4.16)
    const Vec6 F_D = S * (kp_ * De + kd_ * De_dot); // (5.11)
    Vec6 wrench = rot_rv.transpose() * F_D;         // (5.13), flange frame, on the handle

    // -- orientation PD (5.64) in task space: R_r -> R_v R_offset --
    const Mat3 R_err = ps.R.transpose() * (R_v * R_offset_);
    const Eigen::AngleAxisd aa(R_err);
    wrench.tail<3>() += kpo_ * aa.angle() * aa.axis() - kdo_ * twist_r.tail<3>();

    // -- shift mechanism (4.3) --
    const Vec3 v_r = ps.R * twist_r.head<3>();
    const Vec3 f_user = ps.R * ft_f_.head<3>();
    if (shift_) {
        Vec3 f_wall;
        shift_forces({theta[0], theta[1]}, v_r, R_v, f_user, f_wall, out.wall);
        wrench.head<3>() += ps.R.transpose() * f_wall;
    }

    // -- torques (5.16): J_r^T wrench + friction and gravity compensation --
    double g[6];
    check(puma_->gravity(&pp_, q.data(), g), "puma560_gravity", puma560_status_message);
    const Vec6 tau_display = ps.J.transpose() * wrench;
    // the friction compensation's push direction: the net drive on the joints, the display's
    // torque plus the user's measured wrench (the plant sees tau + J^T F_hand)
    const Vec6 tau_net = tau_display + ps.J.transpose() * ft_f_;
    Vec6 tau = tau_display + Eigen::Map<const Vec6>(g) + friction_.torque(qd_est_, tau_net);
    if (!finite(tau)) return stop("commanded torque is NaN or Inf");
    out.tau = tau.cwiseMax(-tau_limit_).cwiseMin(tau_limit_);
    std::string why;
    if (!torque_monitor_.update(out.tau, why)) return stop(why);

    const Vec3 force_base = ps.R * wrench.head<3>();   // on the handle, i.e. on the hand
    out.x_r = ps.x;
    out.x_vd = x_vd;
    out.theta = {theta[0], theta[1]};
    out.e_normal = -(x_vd - ps.x).dot(R_v.col(2));
    out.display_force = {force_base.dot(R_v.col(0)), -force_base.dot(R_v.col(1)),
                         force_base.dot(R_v.col(2))};
    out.ft_filtered_force = ft_f_.head<3>();
}

// H pattern in (theta2, theta1): two vertical channels at theta1 = +-gate, joined by the
// neutral channel at theta2 = 0; walls are Lamé curves (4.23): the outer boundary (allowed
// inside) and the two blocks between the channels (allowed outside).
void Controller::shift_forces(const Eigen::Vector2d &theta, const Vec3 &v_r, const Mat3 &R_v,
                              const Vec3 &f_user, Vec3 &f_wall, bool &wall) const
{
    struct Lame { double x0, y0, a, b; bool inside_allowed; };
    const double block_a = 0.5 * travel_, block_x0 = channel_ + 0.5 * travel_;
    const Lame curves[3] = {
        {0.0, 0.0, travel_, gate_ + channel_, true},          // outer boundary
        {block_x0, 0.0, block_a, gate_ - channel_, false},     // block above neutral
        {-block_x0, 0.0, block_a, gate_ - channel_, false},    // block below neutral
    };
    // x = theta2, y = theta1 (the thesis' (theta2, theta1) patch).  Each wall is its own
    // impedance field and the fields add: at a corner where two walls are crossed both
    // push, instead of one pushing the handle into the other.
    const double x = theta[1], y = theta[0];
    const Vec3 e_now = torus_point(*torus_, tp_, theta);
    const Vec3 n_hat = R_v.col(2);
    const Vec3 v_t = v_r - v_r.dot(n_hat) * n_hat;
    wall = false;
    f_wall.setZero();
    for (const Lame &c : curves) {
        const double dx = x - c.x0, dy = y - c.y0;
        // rho = |dx/a|^n + |dy/b|^n = m^n sum, m the larger ratio: powers of ratios <= 1,
        // so neither overflows nor underflows for large n (derivations/lame.py)
        const double ux = std::fabs(dx / c.a), uy = std::fabs(dy / c.b), m = std::max(ux, uy);
        if (!(m > 0.0)) continue;                    // at the centre: no ray
        // the push-back scale rho^(-1/n): the point of L2 on the ray from the curve's
        // centre with the slope of L1 at P (4.26)-(4.28), cf. (4.29) and ERRATA.md
        const double s = std::pow(std::pow(ux / m, n_) + std::pow(uy / m, n_), -1.0 / n_) / m;
        const bool violated = c.inside_allowed ? s < 1.0 : s > 1.0;   // rho > 1: outside
        if (!violated) continue;
        const Eigen::Vector2d target(c.y0 + s * dy, c.x0 + s * dx);
        f_wall += k_wall_ * (torus_point(*torus_, tp_, target) - e_now);
        wall = true;
    }
    if (wall) f_wall -= d_wall_ * v_t;
    // detent: in a vertical channel, resist towards the click position then pull in past it
    const Vec3 t2 = -R_v.col(1);                      // direction of increasing theta2
    const double w = 0.05, d = std::fabs(theta[1]) - detent_at_;
    if (detent_ > 0.0 && std::fabs(d) < w && std::fabs(std::fabs(theta[0]) - gate_) <= channel_)
        f_wall += detent_ * std::sin(M_PI * d / w) * (theta[1] >= 0 ? 1.0 : -1.0) * t2;
    // friction-compensating push along the user's measured tangential force (1.2)
    const Vec3 f_t = f_user - f_user.dot(n_hat) * n_hat;
    if (push_ > 0.0 && f_t.norm() > push_threshold_) f_wall += push_ * f_t.normalized();
}

}  // namespace servo
