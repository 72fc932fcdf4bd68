// The thesis' servo loop (chapter 6) around the virtual-manipulator displays of 4.2-4.3:
// a fixed-rate controller with zero-order hold over a PUMA 560 plant integrated at a finer
// fixed step, a simulated user, and the safety monitors of 6.4.
//
// The controller talks to the robot only through RobotIO (read encoders and the
// force/torque transducer, write joint torques), so the same Controller runs against a
// real robot.  Everything is sized at construction; the per-tick functions allocate
// nothing.  Units: SI, angles in radians; wrenches are [force; moment].
#pragma once

#include <Eigen/Dense>

#include <array>
#include <cstdio>
#include <map>
#include <memory>
#include <random>
#include <string>
#include <vector>

#include "backends.hpp"    // the model-call seam: our C, CasADi's C or CasADi's C++ API

namespace servo {

using Vec3 = Eigen::Vector3d;
using Vec6 = Eigen::Matrix<double, 6, 1>;
using Mat3 = Eigen::Matrix3d;
using Mat6 = Eigen::Matrix<double, 6, 6>;
using RowMat6 = Eigen::Matrix<double, 6, 6, Eigen::RowMajor>;
using RowMat3 = Eigen::Matrix<double, 3, 3, Eigen::RowMajor>;

// -- configuration ------------------------------------------------------------------------

// Flat "key = value" configuration with a table of defaults; an unknown key is an error.
class Config {
public:
    Config();
    void load(const std::string &path);          // throws std::runtime_error naming the key
    double num(const std::string &key) const;
    std::vector<double> vec(const std::string &key, size_t n) const;  // exactly n numbers
    std::vector<double> list(const std::string &key) const;           // any length
    std::string str(const std::string &key) const;

private:
    std::map<std::string, std::string> values_;
};

Vec6 vec6(const Config &c, const std::string &key);   // a key with exactly 6 numbers
// Throw on a non-zero status, naming the function and, if given, the model's message text
// (e.g. puma560_status_message).
void check(int status, const char *what, const char *(*message)(int) = nullptr);
std::string format_g(double v);                        // printf's %g

// Size limits of a run, checked by hapgen_servo itself (the executables run without the
// Python front end too) and by runtime/scene.py: beyond them a run would exhaust memory or
// take hours, and the double -> integer conversions of the tick counts would overflow.
constexpr double MAX_RATE = 1e7;            // [Hz] controller_rate, plant_rate
constexpr double MAX_PLANT_STEPS = 1e7;     // duration x plant_rate
constexpr double MAX_LOG_ROWS = 1e6;        // duration x controller_rate / log_every
constexpr double MAX_LOG_EVERY = 1e9;       // controller ticks per log row
constexpr size_t MAX_TIMING_SAMPLES = 1u << 20;   // timing samples kept for the percentiles

// Pose of the flange and its Jacobian: x, R (base frame) and J_r (flange frame, rows [v; w]).
struct Pose {
    Vec3 x;
    Mat3 R;
    RowMat6 J;
};
Pose pose(PumaModel &model, const puma560_params &p, const Vec6 &q);
Pose pose(const puma560_params &p, const Vec6 &q);     // on our C
// The controllers' friction compensation smooths the Coulomb step over this speed
// [rad/s] (robot.friction_comp_velocity; default 1e-3, the plant's v_s); see
// FrictionCompensator for what it does below the encoder's speed resolution.
double friction_comp_velocity(const Config &cfg);

// Friction compensation of both controllers.  A speed differentiated from an encoder of
// resolution r at rate f moves in steps of r f (1e-2 rad/s = 10 v_s by default): below
// that it cannot tell motion from a count toggling at rest, and a Coulomb term switched by
// it buzzes by the Coulomb level.  Three laws (robot.friction_comp_mode):
// - "stick" (the default), Karnopp's stick band: where the speed is resolved, |qd_est| >=
//   r f, the APPENDIX law on the estimate (Coulomb step smoothed over
//   robot.friction_comp_velocity); inside the band the Coulomb level in the direction of
//   the drive (tau_cmd, low-passed at 20 Hz), smoothly: Tc tanh((|tau| - 0.5 N m) / 1 N m).
//   One count in one period moves |qd_est| by 0.72 r f (the 200 Hz filter), inside the band, so the torque
//   follows the smooth drive, ~0 on target; a hand dragging the handle slowly is
//   compensated in its direction, and a moving joint sees the full Coulomb level on both
//   sides of r f (no band of uncompensated friction, hence no stick-slip);
// - "speed": the APPENDIX law on the raw estimate (buzzes at rest by the Coulomb level);
// - "resolution": the APPENDIX law on the speed minus a deadband of r f, plus the drive's
//   Coulomb level faded out by the low-passed speed.  Quiet at rest, but between ~0.5 r f
//   and 1.3 r f the compensation falls while the plant's friction is at its Coulomb level:
//   negative damping, stick-slip; on the shift display the handle sticks, then lunges
//   0.048 rad into the channel's end wall (tests/test_servo.py allows 0.03).
class FrictionCompensator {
public:
    // "stick", "speed" or "resolution", as above; the admittance display always uses
    // "speed" (force_speed).
    enum class Mode { speed, resolution, stick };
    FrictionCompensator(const Config &cfg, bool force_speed = false);
    // qd_est [rad/s]; tau_cmd [N m]: the control torque without gravity and friction.
    Vec6 torque(const Vec6 &qd_est, const Vec6 &tau_cmd);

private:
    std::unique_ptr<PumaModel> puma_;             // backend.puma560
    puma560_params p_;
    // the Coulomb level in the direction of the low-passed drive cmd_f_, joint i [N m]
    double drive_coulomb(int i) const;
    double deadband_, a_cmd_, a_speed_;
    Mode mode_;
    Vec6 cmd_f_ = Vec6::Zero(), speed_f_ = Vec6::Zero();   // low-passed torque and |speed|
};

// Sustained torque saturation and chatter (6.4): a controller whose command sits on a
// joint's torque limit is no longer rendering the display, and a saturated torque that
// reverses between its limits many times a second is a limit cycle the user feels as a
// buzz.  Stops when a joint has been saturated for more than safety.saturation_fraction of
// the last safety.saturation_window s, or its saturated torque reversed sign more than
// safety.chatter_rate times per second over the last safety.chatter_window s.  Sized at
// construction; update() allocates nothing unless it trips.
class TorqueMonitor {
public:
    TorqueMonitor(const Config &cfg, const Vec6 &limit);
    // One control period's command (already clamped to the limits); false and the reason
    // (naming the joint and for how long) when it trips.
    bool update(const Vec6 &tau, std::string &reason);

private:
    Vec6 limit_;
    double period_, fraction_, window_s_, chatter_rate_, chatter_s_;
    std::vector<unsigned char> sat_ring_, flip_ring_;   // per tick: bit j = joint j
    std::array<int, 6> sat_count_{}, flip_count_{}, last_side_{};
    size_t sat_pos_ = 0, flip_pos_ = 0;
};

// -- the robot interface --------------------------------------------------------------------

struct SensorReading {
    double t = 0.0;            // [s] time stamp of the reading
    Vec6 q_encoder;            // [rad] encoder angles
    Vec6 ft;                   // [N, N m] F/T transducer: wrench of the user's hand on the handle,
                               // flange frame, saturated at the sensor's range
};

class RobotIO {
public:
    virtual ~RobotIO() = default;
    virtual void read(SensorReading &out) = 0;
    virtual void write(const Vec6 &tau) = 0;     // [N m] joint torques, held until the next write
};

// -- the simulated user -----------------------------------------------------------------------

// A hand that pulls the handle towards a moving target on the torus (spring and damper, plus
// an optional push along the surface normal), a scripted force profile, or (mode "grip", for
// the admittance display) a hand holding the handle: translational and rotational springs and
// dampers towards the grip pose (the handle's start pose, moved by user.grip_path), plus the
// scripted force and moment on top.
class SimulatedUser {
public:
    SimulatedUser(const Config &cfg, const torus_params &torus);
    // Force of the hand on the handle [N], base frame, at time t for handle position x and
    // velocity v (base frame).
    Vec3 force(double t, const Vec3 &x, const Vec3 &v) const;
    Vec3 target(double t) const;                 // [m] target point (hand modes)
    // Moment of the hand [N m], base frame, for handle orientation R and angular velocity w
    // [rad/s] (base frame).
    Vec3 moment(double t, const Mat3 &R, const Vec3 &w) const;
    // The pose the grip holds at t = 0 (the handle's start pose).
    void set_grip(const Vec3 &x0, const Mat3 &R0);
    Vec3 grip_point(double t) const;             // [m] where the grip pulls the handle

private:
    Eigen::Vector2d target_theta(double t) const;
    std::unique_ptr<TorusModel> torus_model_;     // backend.torus
    // user.mode and user.path, read once: the plant asks every step
    enum class Mode { none, hand, script, grip } mode_;
    bool waypoints_path_;
    double k_, d_, normal_push_, k_rot_, d_rot_;
    Eigen::Vector2d centre_, radius_;
    double period_;
    std::vector<double> waypoints_, script_, script_moment_, grip_path_;
    Vec3 grip_x0_ = Vec3::Zero();
    Mat3 grip_R0_ = Mat3::Identity();
    torus_params torus_;
};

// -- the simulated PUMA -----------------------------------------------------------------------

// The full PUMA 560 model (H, C, g, the APPENDIX friction) driven by the held torques and the
// hand's wrench, RK4 at the plant rate; encoders with a resolution; a six-axis transducer
// with Gaussian noise and its range limits; a watchdog that cuts the power when no torque
// is written for too long (6.4); fault injection for the tests.
class SimulatedPuma : public RobotIO {
public:
    SimulatedPuma(const Config &cfg, const SimulatedUser &user, const Vec6 &q0);
    ~SimulatedPuma();
    SimulatedPuma(const SimulatedPuma &) = delete;
    SimulatedPuma &operator=(const SimulatedPuma &) = delete;
    void read(SensorReading &out) override;
    void write(const Vec6 &tau) override;
    void step(double dt);                        // advance the plant by one plant step
    double time() const { return t_; }
    const Vec6 &q() const { return q_; }
    const Vec6 &qd() const { return qd_; }
    const Vec3 &hand_force() const { return f_hand_; }
    const Vec3 &hand_moment() const { return m_hand_; }
    bool powered() const { return powered_; }
    const std::string &trip_reason() const { return trip_; }
    double kinetic_energy() const;               // [J] 1/2 qd^T H qd (true state)
    const puma560_params &params() const { return p_; }
    PumaModel &model() const { return *puma_; }  // backend.puma560 (the plant's instance)

private:
    void derivative(const Vec6 &q, const Vec6 &qd, Vec6 &qdd) const;
    void update_hand();                          // the hand's wrench at the current state
    void step_rk4(double dt);
    std::unique_ptr<PumaModel> puma_;             // backend.puma560
    puma560_params p_;
    const SimulatedUser &user_;
    Vec6 q_, qd_, tau_, F_r_;
    Vec3 f_hand_ = Vec3::Zero(), m_hand_ = Vec3::Zero();
    double t_ = 0.0, last_write_ = 0.0, watchdog_, enc_res_;
    Vec6 ft_limit_;
    double noise_f_, noise_m_;
    double nan_at_, ft_over_at_;
    bool powered_ = true, faulted_ = false;     // faulted_: the plant model refused a state
    std::string trip_;
    mutable std::mt19937_64 rng_;
    // plant_trace: the inputs of every plant step (tau, F_r: 12 doubles, binary), held over
    // the step as RK4 sees them, so that another integrator can replay the plant
    // (runtime/studies/cvodes_reference.py)
    std::FILE *trace_ = nullptr;
};

// -- the display controller -------------------------------------------------------------------

// Every field starts at zero: a stop before a field is computed logs 0, never stale memory.
struct ControlOutput {
    Vec6 tau = Vec6::Zero();        // [N m] saturated
    Vec3 x_r = Vec3::Zero(), x_vd = Vec3::Zero();  // [m] handle and nearest torus point, base frame
    Eigen::Vector2d theta = Eigen::Vector2d::Zero();  // [rad] virtual manipulator angles
    double e_normal = 0.0;          // [m] signed distance from the torus, outward +
    Vec3 display_force = Vec3::Zero();  // [N] force the robot applies to the hand: (F_theta1, F_theta2, F_normal)
    Vec3 ft_filtered_force = Vec3::Zero();  // [N] filtered transducer force, flange frame
    bool wall = false;              // a shift wall pushes back
    bool stop = false;              // a safety monitor tripped
    std::string reason;
};

// The virtual-manipulator impedance display (5.13), (5.16) with the orientation PD of (5.64)
// (task space, R_r -> R_v times the constant handle offset), the shift mechanism of 4.3
// (Lamé walls, detent, friction-compensating push), and the input/output safety monitors.
class Controller {
public:
    Controller(const Config &cfg, const Vec6 &q0);
    // One control period: dt is the measured time since the previous call [s].
    void step(const SensorReading &in, double dt, ControlOutput &out);
    const torus_params &torus() const { return tp_; }
    PumaModel &puma_model() { return *puma_; }
    TorusModel &torus_model() { return *torus_; }

private:
    void shift_forces(const Eigen::Vector2d &theta, const Vec3 &v_r, const Mat3 &R_v,
                      const Vec3 &f_user, Vec3 &f_wall, bool &wall) const;
    std::unique_ptr<PumaModel> puma_;             // backend.puma560
    std::unique_ptr<TorusModel> torus_;           // backend.torus
    puma560_params pp_;
    torus_params tp_;
    double kp_, kd_, kpo_, kdo_, period_, jitter_limit_;
    bool shift_;
    double n_, gate_, channel_, travel_, k_wall_, d_wall_, detent_, detent_at_, push_,
        push_threshold_;
    Vec6 tau_limit_, q_lower_, q_upper_, ft_limit_;
    double a_ft_, a_vel_;
    FrictionCompensator friction_;
    TorqueMonitor torque_monitor_;
    Mat3 R_offset_;
    Vec6 q_prev_, qd_est_, ft_f_;
    bool first_ = true;
};

}  // namespace servo
