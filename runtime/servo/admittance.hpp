// The admittance display of thesis 4.1: the user's measured wrench drives the dumbbell
// (runtime/hybrid, every constraint mode and switch), the dumbbell's motion becomes the
// robot's desired motion through J_r (4.2)-(4.5), and a computed-torque controller with PD
// (4.7) makes the PUMA follow.  Built into `hapgen_admittance` (links the dumbbell too).
#pragma once

#include "backends_dumbbell.hpp"
#include "servo.hpp"

extern "C" {
#include "dumbbell_hybrid.h"
}

namespace servo {

// Every field starts at zero: a stop before a field is computed logs 0, never stale memory.
struct AdmittanceOutput {
    Vec6 tau = Vec6::Zero();        // [N m] saturated
    Vec3 x_r = Vec3::Zero(), x_d = Vec3::Zero();  // [m] handle and dumbbell centre, base frame
    double e_pos = 0.0;             // [m] |x_d - x_r|
    double e_rot = 0.0;             // [rad] angle of R_r^T R_d
    double sigma_min = 0.0;         // smallest singular value of J_r at q_d
    Vec3 force = Vec3::Zero();      // [N] filtered user force on the dumbbell, base frame
    Vec3 v_d = Vec3::Zero();        // [m/s] dumbbell velocity, base frame
    Vec3 moment = Vec3::Zero();     // [N m] filtered user moment (+ angular box), base frame
    Vec3 w_d = Vec3::Zero();        // [rad/s] dumbbell angular velocity, base frame
    Vec3 rot_d = Vec3::Zero(), rot_r = Vec3::Zero();  // [rad] rotation vectors of dumbbell and handle from the
                                    // start orientation, base frame
    double spin[2] = {0.0, 0.0};    // [rad/s] wheel angular velocities about the axle (u7, u8)
    int mode = 0;                   // dumbbell constraint mode (dbh mode index)
    double energy = 0.0;            // [J] dumbbell T + V
    double port_work = 0.0;         // [J] work of the measured wrench on the handle so far
    double dissipated = 0.0;        // [J] port work - stored energy change (passivity observer)
    bool stop = false;
    std::string reason;
};

class AdmittanceController {
public:
    AdmittanceController(const Config &cfg, const Vec6 &q0);
    void step(const SensorReading &in, double dt, AdmittanceOutput &out);

private:
    Vec6 pinv_times(const RowMat6 &J, const Vec6 &x, double &sigma_min);
    // the proxy coupling at a singularity: the dumbbell's lead on q_d along the lost direction
    // u_min_ is bounded (pose put back, speed away taken out by a constraint impulse); twist
    // and err are those of the projected dumbbell; returns the weight (0 when sigma >= eps)
    double project_unachievable(const Pose &pd, double sigma_min, const Vec6 &qd_d,
                                Vec6 &twist, Vec6 &err);
    // the escape along the null vector once the user pushes towards the reachable side of
    // a fold, at a speed that follows the dumbbell's lead on q_d along u, lead [m or rad];
    // returns the joint rate [rad/s] it adds to qd_d
    Vec6 escape_rate(const Pose &pd, double sigma_min, double weight, const Vec6 &wrench,
                     double lead, double dt);
    Vec6 u_min_ = Vec6::Zero();               // last sample's left singular vector of sigma_min
    Vec6 v_null_ = Vec6::Zero();              // last sample's right singular vector of sigma_min
    double escape_speed_ = 0.0;               // [rad/s] along +-v_null_, >= 0
    Vec6 escape_prev_ = Vec6::Zero();         // [rad/s] last sample's escape joint rate
    bool proxy_impulse_ = false;              // this sample's projection changed the speeds
    bool null_catching_up_ = false;           // the DLS's rate along v_null_ still bounded
    double escape_sign_ = 1.0;                // which branch of the fold the escape takes
    std::unique_ptr<PumaModel> puma_;         // backend.puma560
    puma560_params pp_;
    std::unique_ptr<DumbbellModel> dumbbell_;  // backend.dumbbell: dcfg_.backend's table
    dbh_config dcfg_;
    dbh_state ds_;
    double kp_, kv_, kc_, eps_, lambda_, period_, jitter_limit_, box_, k_box_, d_box_;
    double angle_box_, k_angle_, d_angle_;
    Vec3 box_centre_;
    Mat3 R_start_;
    Vec6 tau_limit_, q_lower_, q_upper_, ft_limit_;
    double noise_f_, noise_m_;                // [N], [N m] transducer noise (push threshold)
    double a_ft_, a_vel_, passivity_limit_;
    FrictionCompensator friction_;
    TorqueMonitor torque_monitor_;
    double port_work_ = 0.0, stored0_ = 0.0;
    Vec6 q_prev_, qd_est_, ft_f_, q_d_, qd_d_;
    bool first_ = true;
};

}  // namespace servo
