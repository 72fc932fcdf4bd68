// The admittance display of the dumbbell; see admittance.hpp.
#include "admittance.hpp"

#include <algorithm>
#include <cmath>
#include <stdexcept>

namespace servo {

static Mat3 quat_rot(const dbh_config &cfg, const dbh_state &s)
{
    double r[9];
    check(dbh_rotation(&cfg, &s, r), "dbh_rotation", dbh_status_message);
    return Eigen::Map<const RowMat3>(r);
}

static Vec3 log_so3(const Mat3 &R)
{
    const Eigen::AngleAxisd aa(R);
    return aa.angle() * aa.axis();
}

static Mat3 exp_so3(const Vec3 &r)
{
    const double angle = r.norm();
    if (!(angle > 0.0)) return Mat3::Identity();
    return Eigen::AngleAxisd(angle, r / angle).toRotationMatrix();
}

// The escape from a fold singularity along the null vector: the fastest any joint moves in
// it and the acceleration that speed ramps with (bounded per joint: the null vector's
// wrist part, which keeps the flange's orientation, is larger than its arm part - twice at
// the shoulder), and the smallest curvature it acts on (the wrist's saddle has none at all:
// moving q4 against q6 at q5 = 0 does not move the flange).  At the shoulder the flange's
// reach along u grows as kappa s^2 / 2, kappa ~ 0.017 m/rad^2 per unit of the normalised
// null vector (0.14 per unit of its arm part, q1 with q2 compensating): sigma reaches
// dls_eps after s ~ 1.2 rad on the faster branch, 1.8 on the other.  With these limits a
// 4 N push of 0.6 s gets there in 0.73 s (the old 0.5 rad/s, 2 rad/s^2 on the unit vector
// got to s ~ 0.35, sigma 0.0055), joint 1 at 35 % of its torque limit.
static constexpr double kEscapeSpeed = 2.0;      // rad/s, fastest joint
static constexpr double kEscapeAccel = 6.0;      // rad/s^2, fastest joint
static constexpr double kNullAccel = 2.0;        // rad/s^2, any other motion along v at sigma = 0
static constexpr double kNullSpeed = 0.5;        // rad/s, any other motion along v at sigma = 0
static constexpr double kNullWeightFloor = 0.25; // the acceleration bound's largest: 4 kNullAccel
static constexpr double kMinCurvature = 1e-3;    // m/rad^2 (or rad/rad^2)
static constexpr double kCurvatureStep = 1e-4;   // rad, central difference along v
// How far along each branch of the fold the escape looks to choose the one that opens
// faster (sigma grows faster along one side: at the shoulder 0.009 against 0.006 at 0.4 rad).
static constexpr double kBranchProbe = 0.2;      // rad along the normalised null vector
// The dumbbell's largest lead on q_d along the lost direction at a singularity [m or rad].
static constexpr double kProxyLag = 2e-3;

AdmittanceController::AdmittanceController(const Config &cfg, const Vec6 &q0)
    : puma_(make_puma_model(cfg)), pp_(PUMA560_PARAMS_DEFAULT), kp_(cfg.num("admittance.kp")), kv_(cfg.num("admittance.kv")),
      kc_(cfg.num("admittance.kc")), eps_(cfg.num("admittance.dls_eps")),
      lambda_(cfg.num("admittance.dls_lambda")), period_(1.0 / cfg.num("controller_rate")),
      jitter_limit_(cfg.num("safety.jitter_limit")), box_(cfg.num("dumbbell.box")),
      k_box_(cfg.num("dumbbell.k_box")), d_box_(cfg.num("dumbbell.d_box")),
      angle_box_(cfg.num("dumbbell.angle_box")), k_angle_(cfg.num("dumbbell.k_angle_box")),
      d_angle_(cfg.num("dumbbell.d_angle_box")), tau_limit_(vec6(cfg, "robot.torque_limit")),
      q_lower_(vec6(cfg, "robot.joint_lower")), q_upper_(vec6(cfg, "robot.joint_upper")),
      ft_limit_(vec6(cfg, "ft.limit")), noise_f_(cfg.num("ft.noise_force")),
      noise_m_(cfg.num("ft.noise_torque")), passivity_limit_(cfg.num("safety.passivity_limit")),
      friction_(cfg, true), torque_monitor_(cfg, tau_limit_)
{
    dbh_config_default(&dcfg_);
    dumbbell_ = make_dumbbell_model(cfg);
    dcfg_.backend = dumbbell_->table();
    dcfg_.model.m_D = cfg.num("dumbbell.m_D");
    dcfg_.model.m_w1 = cfg.num("dumbbell.m_w1");
    dcfg_.model.m_w2 = cfg.num("dumbbell.m_w2");
    dcfg_.model.r = cfg.num("dumbbell.r");
    dcfg_.model.R = cfg.num("dumbbell.R");
    dcfg_.model.L = cfg.num("dumbbell.L");
    dcfg_.model.g = cfg.num("dumbbell.g");
    dcfg_.model.z_s = cfg.num("dumbbell.z_s");
    dcfg_.integrator = dbh_integrator(cfg.str("dumbbell.integrator").c_str());
    if (dcfg_.integrator < 0)
        throw std::runtime_error("config key dumbbell.integrator must be rk4, euler, "
                                 "semi_implicit_euler or midpoint");
    const std::string wheels = cfg.str("dumbbell.wheels");
    dcfg_.wheels = wheels == "free" ? DBH_WHEELS_FREE : wheels == "rigid" ? DBH_WHEELS_RIGID
                   : wheels == "locked" ? DBH_WHEELS_LOCKED : -1;
    const std::string surface = cfg.str("dumbbell.surface");
    dcfg_.surface = surface == "none" ? DBH_SURFACE_NONE
                    : surface == "rolling" ? DBH_SURFACE_ROLLING
                    : surface == "frictionless" ? DBH_SURFACE_FRICTIONLESS : -1;
    const char *field = nullptr;
    if (dbh_check_config(&dcfg_, &field) != DBH_OK)
        throw std::runtime_error(std::string("dumbbell configuration: ") + field);
    // Refuse a dumbbell lighter than the display can render at this rate: the smallest
    // stable mass and inertia scale as rate^-1 and rate^-1.25 (hapgen stability, default
    // hand and gains; the limits carry a factor 2 of margin).  0 turns the check off.
    {
        const double rate = cfg.num("controller_rate");
        const double m_min = cfg.num("admittance.min_mass_1kHz") * 1000.0 / rate;
        const double I_min = cfg.num("admittance.min_inertia_1kHz") * std::pow(1000.0 / rate, 1.25);
        const double mass = dcfg_.model.m_D + dcfg_.model.m_w1 + dcfg_.model.m_w2;
        double M[36];
        const double eye[9] = {1, 0, 0, 0, 1, 0, 0, 0, 1};
        check(dumbbell_rigid_mass_matrix(&dcfg_.model, eye, M), "dumbbell_rigid_mass_matrix",
              dumbbell_status_message);
        const Mat3 I_D = Eigen::Map<const RowMat6>(M).topLeftCorner<3, 3>();
        const double inertia = Eigen::SelfAdjointEigenSolver<Mat3>(I_D).eigenvalues()[0];
        if (mass < m_min)
            throw std::runtime_error(
                "dumbbell mass m_D + m_w1 + m_w2 = " + std::to_string(mass) + " kg is below " +
                std::to_string(m_min) + " kg, the smallest the display renders stably at " +
                std::to_string(rate) + " Hz (admittance.min_mass_1kHz); raise the masses or "
                "controller_rate");
        if (inertia < I_min)
            throw std::runtime_error(
                "dumbbell's smallest principal inertia " + std::to_string(inertia) +
                " kg m^2 is below " + std::to_string(I_min) + " kg m^2, the smallest the "
                "display renders at " + std::to_string(rate) + " Hz (admittance."
                "min_inertia_1kHz); raise the masses or sizes, or controller_rate");
    }
    // the dumbbell starts at the handle: axle centre at the flange origin, D = flange axes
    const Pose ps = pose(*puma_, pp_, q0);
    const Eigen::Quaterniond q(ps.R);
    for (int i = 0; i < 3; ++i) ds_.pos[i] = ps.x[i];
    ds_.quat[0] = q.w(); ds_.quat[1] = q.x(); ds_.quat[2] = q.y(); ds_.quat[3] = q.z();
    ds_.phi[0] = ds_.phi[1] = 0.0;
    for (double &u : ds_.u) u = 0.0;
    ds_.contacts = 0;
    ds_.t = 0.0;
    dbh_info info;
    check(dbh_settle(&dcfg_, &ds_, &info), "dbh_settle", dbh_status_message);
    box_centre_ = ps.x;
    R_start_ = ps.R;
    double T0 = 0.0, V0 = 0.0;
    dbh_energy(&dcfg_, &ds_, &T0, &V0);
    stored0_ = T0 + V0;
    a_ft_ = 1.0 - std::exp(-2.0 * M_PI * cfg.num("ft.cutoff") * period_);
    a_vel_ = 1.0 - std::exp(-2.0 * M_PI * cfg.num("velocity.cutoff") * period_);
    q_prev_ = q_d_ = q0;
    qd_est_.setZero();
    qd_d_.setZero();
    ft_f_.setZero();
}

// J^+ x by damped least squares: J^T (J J^T + l2 I)^-1 x, which is V S/(S^2 + l2) U^T x.  The
// damping rises smoothly from 0 as the smallest singular value falls below eps (Nakamura &
// Hanafusa), so q_d stays bounded at singularities.  sigma_min = |J^T u| for the left
// singular vector u of the smallest singular value, found by inverse iteration on J J^T
// from the previous sample's u (J moves little in a sample: two iterations keep it; the
// first sample takes it from a symmetric eigensolver).  Measured on u, not from the eigenvalue, it keeps its absolute
// accuracy (1e-16, where sqrt(lambda) would have 1e-8).  A fifth of a Jacobi SVD's cost.
Vec6 AdmittanceController::pinv_times(const RowMat6 &J, const Vec6 &x, double &sigma_min)
{
    const Mat6 A = J * J.transpose();
    // a shift of 1e-14 of the trace (above round-off, which can make A indefinite at a rank
    // loss) keeps the factor positive definite; the eigenvectors do not move, and the
    // undamped solve moves by at most 1e-14 trace / eps^2 relative (~1e-11)
    Mat6 shifted = A;
    shifted.diagonal().array() += 1e-14 * A.trace() + 1e-300;
    const Eigen::LDLT<Mat6> factor(shifted);
    Vec6 u = u_min_;
    if (!(u.squaredNorm() > 0.5)) u = Eigen::SelfAdjointEigenSolver<Mat6>(A).eigenvectors().col(0);
    for (int k = 0; k < 2; ++k) {
        const Vec6 w = factor.solve(u);
        const double n = w.norm();
        if (!(n > 0.0) || !std::isfinite(n)) break;
        u = w / n;
    }
    u_min_ = u;
    sigma_min = (J.transpose() * u).norm();
    const double l2 = sigma_min >= eps_ ? 0.0
                      : lambda_ * lambda_ * (1.0 - (sigma_min / eps_) * (sigma_min / eps_));
    if (l2 == 0.0) return J.transpose() * factor.solve(x);
    Mat6 damped = A;
    damped.diagonal().array() += l2;
    return J.transpose() * damped.ldlt().solve(x);
}

// Proxy ("god object") coupling at a singularity: the dumbbell never runs away from what
// q_d can follow.  Along the lost left-singular direction u (flange-frame twist, [m; rad])
// the dumbbell may lead q_d's pose by at most kProxyLag / w, w = 1 - (sigma/eps)^2 the weight
// the damping rises with (no bound far from the singularity, kProxyLag at it): beyond, it is
// put back on the bound (no work with gravity off, 7.1) and its speed away from q_d along u
// is taken out, along u only (an impulse along M^-1 u would turn a mixed [m; rad] u into a
// jump of the angular speed, which the wrist would follow) as far as that only removes
// kinetic energy, the rest by an impulse along the constraint normal n (twist . u = n .
// speeds), which always does: the passivity observer sees dissipation, never generation.  The user feels the lost direction as the
// stiff constraint the real arm is there; the lag it leaves, times kc, is what the DLS turns
// into joint rates as sigma grows (kc kProxyLag / (2 dls_lambda) ~ 1 rad/s at most: no lunge).
double AdmittanceController::project_unachievable(const Pose &pd, double sigma_min,
                                                  const Vec6 &qd_d, Vec6 &twist, Vec6 &err)
{
    proxy_impulse_ = false;
    if (!(sigma_min < eps_)) return 0.0;
    const double w = 1.0 - (sigma_min / eps_) * (sigma_min / eps_);
    const Vec6 &u = u_min_;
    const double lead = u.dot(err), bound = kProxyLag / w;
    if (!(std::fabs(lead) > bound)) return w;
    const double side = lead > 0.0 ? 1.0 : -1.0;
    const Mat3 R_d = quat_rot(dcfg_, ds_);
    const double away = side * (u.dot(twist) - u.dot(pd.J * qd_d));   // relative speed along u
    if (away > 0.0) {
        double rot[9], M[36];
        Eigen::Map<RowMat3> rot_map(rot);
        rot_map = R_d;
        check(dumbbell_rigid_mass_matrix(&dcfg_.model, rot, M), "dumbbell_rigid_mass_matrix",
              dumbbell_status_message);
        Vec6 n;                               // speeds u1-u3: omega in D, u4-u6: v in F
        n.head<3>() = R_d.transpose() * (pd.R * u.tail<3>());
        n.tail<3>() = pd.R * u.head<3>();     // twist = T speeds, T orthogonal: u along n
        Eigen::Map<Vec6> speeds(ds_.u);
        const Eigen::Map<const RowMat6> Mm(M);
        const double delta = side * away, p = n.dot(Mm * speeds), k = n.dot(Mm * n);
        // the change -beta delta n takes out kinetic energy, -beta delta p + beta^2 delta^2
        // k / 2 <= 0, for beta <= 2 p / (delta k): all of it where that allows
        const double beta = delta * p > 0.0 && k > 0.0 ? std::min(1.0, 2.0 * p / (delta * k)) : 0.0;
        speeds -= (beta * delta) * n;
        // the rest by an impulse along the constraint normal, -mu M^-1 n, which always only
        // removes kinetic energy: -(rest)^2 / (2 n M^-1 n)
        const Vec6 Minv_n = Mm.ldlt().solve(n);
        const double rest = (1.0 - beta) * delta, kinv = n.dot(Minv_n);
        if (rest != 0.0 && kinv > 0.0) speeds -= (rest / kinv) * Minv_n;
        proxy_impulse_ = true;
    }
    err -= (lead - side * bound) * u;
    const Vec3 x_d = pd.x + pd.R * err.head<3>();
    const Mat3 R_new = pd.R * exp_so3(err.tail<3>());
    Eigen::Quaterniond q(R_new);
    q.normalize();
    if (q.w() * ds_.quat[0] + q.x() * ds_.quat[1] + q.y() * ds_.quat[2] + q.z() * ds_.quat[3] < 0.0)
        q.coeffs() = -q.coeffs();
    for (int i = 0; i < 3; ++i) ds_.pos[i] = x_d[i];
    ds_.quat[0] = q.w(); ds_.quat[1] = q.x(); ds_.quat[2] = q.y(); ds_.quat[3] = q.z();
    if (ds_.contacts) {                       // back onto the contact constraints
        dbh_info info;
        check(dbh_settle(&dcfg_, &ds_, &info), "dbh_settle", dbh_status_message);
    }
    twist.head<3>() = pd.R.transpose() * Vec3(ds_.u[3], ds_.u[4], ds_.u[5]);
    twist.tail<3>() = pd.R.transpose() * (R_new * Vec3(ds_.u[0], ds_.u[1], ds_.u[2]));
    return w;
}

// The escape from a fold (the shoulder): there the pose along u is x_u(s) = x_u(0) +
// kappa s^2 / 2 along the null vector v (J v = sigma u), whichever way s goes; once the user
// pushes along u (the generalized force u . wrench beyond three times the transducer's noise
// on u) towards the side kappa opens to, q_d moves along v at a speed that follows how hard
// the dumbbell presses on the proxy there (its lead over the proxy's bound: the arm never
// outruns the dumbbell, which would make it turn back at the hand-over to the DLS), ramped
// (kEscapeAccel) and kEscapeSpeed w at most on the fastest joint, so the lost direction
// becomes achievable and the proxy and the damping blend back out as sigma grows.  Of the
// two branches it takes the one along which sigma grows faster (kBranchProbe).  Pushed
// towards the side the fold closes (out of reach) or at a saddle (kappa ~ 0) it does not
// move: the wrist, and the folded elbow, whose null vector turns the folded arm about the
// joint-2 axis the wrist centre lies on (q2 against q5) - a self-motion, along which
// nothing opens; there the fold opens only 0.57 rad further along it (q2 = -1.57 from -1),
// where joint 3 moves the wrist centre horizontally and q1 with q3 becomes a second null
// direction with kappa 0.068 m/rad^2.
static double smallest_singular_value(const RowMat6 &J)
{
    const double l = Eigen::SelfAdjointEigenSolver<Mat6>(J.transpose() * J,
                                                         Eigen::EigenvaluesOnly).eigenvalues()[0];
    return std::sqrt(std::max(0.0, l));
}

Vec6 AdmittanceController::escape_rate(const Pose &pd, double sigma_min, double weight,
                                       const Vec6 &wrench, double lead, double dt)
{
    double target = 0.0;
    if (sigma_min < eps_ || null_catching_up_) {
        const Eigen::SelfAdjointEigenSolver<Mat6> es(pd.J.transpose() * pd.J);
        Vec6 v = es.eigenvectors().col(0);
        if (v.dot(v_null_) < 0.0) v = -v;     // continuous from sample to sample
        v_null_ = v;
    }
    if (sigma_min < eps_) {
        const Vec6 &v = v_null_;
        const Vec6 &u = u_min_;
        const double push = u.dot(wrench);
        const double threshold = 3.0 * std::hypot(noise_f_ * u.head<3>().norm(),
                                                  noise_m_ * u.tail<3>().norm()) + 1e-9;
        const double h = kCurvatureStep;
        const double kappa = u.dot(pose(*puma_, pp_, q_d_ + h * v).J * v -
                                   pose(*puma_, pp_, q_d_ - h * v).J * v) / (2.0 * h);
        const bool pushing = std::fabs(push) > (escape_speed_ > 0.0 ? 0.5 : 1.0) * threshold &&
                             kappa * push > 0.0;
        // how hard the dumbbell presses on the proxy towards the open side: its lead on q_d
        // along u over the proxy's bound, 1 at the bound, 0 when the arm has caught up
        const double pressing = std::clamp(std::copysign(lead, kappa) * weight / kProxyLag, 0.0, 1.0);
        if ((pushing || escape_speed_ > 0.0) && std::fabs(kappa) > kMinCurvature) {
            // the speed follows the pressure, so the arm never outruns the dumbbell (it would
            // have to come back); the fastest joint at kEscapeSpeed w at most
            target = pressing * weight * kEscapeSpeed / v.cwiseAbs().maxCoeff();
            if (escape_speed_ == 0.0) {
                const double plus = smallest_singular_value(pose(*puma_, pp_, q_d_ + kBranchProbe * v).J);
                const double minus = smallest_singular_value(pose(*puma_, pp_, q_d_ - kBranchProbe * v).J);
                escape_sign_ = plus >= minus ? 1.0 : -1.0;
            }
        }
    }
    const double v_max = v_null_.cwiseAbs().maxCoeff();      // >= 1/sqrt(6) once set
    const double dv = kEscapeAccel / (v_max > 0.0 ? v_max : 1.0) * dt;
    escape_speed_ = std::max(0.0, escape_speed_ + std::clamp(target - escape_speed_, -dv, dv));
    return escape_sign_ * escape_speed_ * v_null_;
}

void AdmittanceController::step(const SensorReading &in, double dt, AdmittanceOutput &out)
{
    out.stop = false;
    out.reason.clear();
    auto stop = [&](const std::string &why) {
        out.stop = true;
        out.reason = why;
        out.tau.setZero();
    };
    if (!in.q_encoder.allFinite() || !in.ft.allFinite()) return stop("sensor reading is NaN or Inf");
    // the first sample too: the loop's schedule starts at t = 0 (dt is measured from -period)
    if (!(std::fabs(dt - period_) <= jitter_limit_))
        return stop("sample-period jitter: period " + std::to_string(dt) + " s");
    for (int i = 0; i < 6; ++i) {
        if (std::fabs(in.ft[i]) >= ft_limit_[i])
            return stop("force/torque transducer at its range on axis " + std::to_string(i + 1) +
                        " (" + format_g(ft_limit_[i]) + (i < 3 ? " N" : " N m") +
                        ", ft.limit): the user's wrench is beyond what it measures");
        if (in.q_encoder[i] < q_lower_[i] || in.q_encoder[i] > q_upper_[i])
            return stop("joint " + std::to_string(i + 1) + " outside its limits");
    }
    const Vec6 &q = in.q_encoder;
    if (!first_) qd_est_ += a_vel_ * ((q - q_prev_) / dt - qd_est_);
    q_prev_ = q;
    ft_f_ += (first_ ? 1.0 : a_ft_) * (in.ft - ft_f_);
    first_ = false;
    const Pose ps = pose(*puma_, pp_, q);
    // passivity observer (Hannaford & Ryu): the work the user's measured wrench does on the
    // handle, against what the virtual dumbbell and box store
    port_work_ += ft_f_.dot(ps.J * qd_est_) * dt;

    // -- the dumbbell under the user's wrench (filtered transducer) and the virtual box --
    const Vec3 pos(ds_.pos[0], ds_.pos[1], ds_.pos[2]);
    const Mat3 R_d0 = quat_rot(dcfg_, ds_);
    Vec3 force = ps.R * ft_f_.head<3>();                 // base frame, at D* = the handle
    out.force = force;
    const Vec3 lo = box_centre_.array() - box_, hi = box_centre_.array() + box_;
    // the virtual box (7.1): a spring-damper wall on each face the dumbbell is beyond
    const Vec3 beyond = pos.cwiseMax(lo).cwiseMin(hi) - pos;
    const Vec3 v(ds_.u[3], ds_.u[4], ds_.u[5]);
    for (int i = 0; i < 3; ++i)
        if (beyond[i] != 0.0) force[i] += k_box_ * beyond[i] - d_box_ * v[i];
    const double box_energy = 0.5 * k_box_ * beyond.squaredNorm();
    // the angular box (7.1, the spikes of Figures 7.10-7.12 and 7.19): a spring-damper on
    // each component of the rotation vector from the start orientation beyond angle_box
    const Vec3 w_base = R_d0 * Vec3(ds_.u[0], ds_.u[1], ds_.u[2]);
    const Vec3 rv = log_so3(R_d0 * R_start_.transpose());
    Vec3 moment_base = ps.R * ft_f_.tail<3>();
    const Vec3 rv_beyond = rv.cwiseMax(Vec3::Constant(-angle_box_))
                               .cwiseMin(Vec3::Constant(angle_box_)) - rv;
    for (int i = 0; i < 3; ++i)
        if (rv_beyond[i] != 0.0) moment_base[i] += k_angle_ * rv_beyond[i] - d_angle_ * w_base[i];
    out.moment = moment_base;
    const Vec3 moment = R_d0.transpose() * moment_base;                   // D components
    dbh_info info;
    const int st = dbh_step(&dcfg_, &ds_, force.data(), moment.data(), dt, &info);
    if (st != DBH_OK) return stop(std::string("dumbbell: ") + dbh_status_message(st));

    // -- desired flange motion = the dumbbell's (4.2)-(4.5), drift corrected --
    const Vec3 x_d0(ds_.pos[0], ds_.pos[1], ds_.pos[2]);
    const Mat3 R_d0_step = quat_rot(dcfg_, ds_);
    const Pose pd = pose(*puma_, pp_, q_d_);
    Vec6 twist;                                          // flange frame of q_d
    twist.head<3>() = pd.R.transpose() * Vec3(ds_.u[3], ds_.u[4], ds_.u[5]);
    twist.tail<3>() = pd.R.transpose() * (R_d0_step * Vec3(ds_.u[0], ds_.u[1], ds_.u[2]));
    Vec6 err;                                            // pose error of q_d, flange frame
    err.head<3>() = pd.R.transpose() * (x_d0 - pd.x);
    err.tail<3>() = log_so3(pd.R.transpose() * R_d0_step);
    double sigma_min = 0.0;
    Vec6 qd_d = pinv_times(pd.J, twist + kc_ * err, sigma_min);
    Vec6 wrench;                                         // on the dumbbell, flange frame
    wrench.head<3>() = pd.R.transpose() * force;
    wrench.tail<3>() = pd.R.transpose() * moment_base;
    const double weight = project_unachievable(pd, sigma_min, qd_d, twist, err);
    if (weight > 0.0) {
        double sigma_again = 0.0;
        qd_d = pinv_times(pd.J, twist + kc_ * err, sigma_again);
    }
    const Vec6 escape = escape_rate(pd, sigma_min, weight, wrench, u_min_.dot(err), dt);
    if (weight > 0.0 || null_catching_up_) {
        // along the null vector the task rate is sigma times the joint rate: the DLS asks for
        // fast joint motion there for little task motion; its speed and acceleration are
        // bounded (kNullSpeed / w, kNullAccel / w), and what q_d does not follow the proxy
        // holds back next sample.  The acceleration bound stays finite as w -> 0 and holds
        // on past sigma = eps until the rate has caught up with the DLS's: else the rate it
        // still lags by there (1.2 rad/s leaving the shoulder) would be a step.  The escape
        // has its own limits: it is bounded apart.
        const double c = v_null_.dot(qd_d), c_prev = v_null_.dot(qd_d_ - escape_prev_);
        const double dc = kNullAccel / std::max(weight, kNullWeightFloor) * dt;
        const double c_max = weight > 0.0 ? kNullSpeed / weight : HUGE_VAL;
        // towards the capped rate, at the bounded acceleration: a rate above the cap (the arm
        // coming back into the fold at speed) is braked, not cut in one sample
        const double c_new = c_prev + std::clamp(std::clamp(c, -c_max, c_max) - c_prev, -dc, dc);
        qd_d += (c_new - c) * v_null_;
        null_catching_up_ = c_new != c;
    }
    qd_d += escape;
    escape_prev_ = escape;
    const Vec3 x_d(ds_.pos[0], ds_.pos[1], ds_.pos[2]);   // after the projection
    const Mat3 R_d = quat_rot(dcfg_, ds_);
    // an impact (or the proxy's impulse) jumps the dumbbell's velocity: no robot can follow a
    // step in velocity, so its (infinite) acceleration is left out of the feed-forward and the
    // PD takes it up
    const Vec6 qdd_d = info.impacts || proxy_impulse_ ? Vec6::Zero().eval()
                                                      : Vec6((qd_d - qd_d_) / dt);
    q_d_ += qd_d * dt;
    qd_d_ = qd_d;
    // the state is logged before the checks below, so a stop's row shows where it stopped
    out.x_r = ps.x;
    out.x_d = x_d;
    out.e_pos = (x_d - ps.x).norm();
    out.e_rot = Eigen::AngleAxisd(ps.R.transpose() * R_d).angle();
    out.sigma_min = sigma_min;
    out.v_d = Vec3(ds_.u[3], ds_.u[4], ds_.u[5]);
    out.w_d = R_d * Vec3(ds_.u[0], ds_.u[1], ds_.u[2]);
    out.rot_d = log_so3(R_d * R_start_.transpose());
    out.rot_r = log_so3(ps.R * R_start_.transpose());
    out.spin[0] = ds_.u[6];
    out.spin[1] = ds_.u[7];
    out.mode = info.mode;

    // -- computed torque with PD (4.7), cancelling the user's wrench (F_r = -ft) --
    double H[36], cq[6], g[6];
    check(puma_->dynamics_terms(&pp_, q.data(), qd_est_.data(), H, cq, g),
          "puma560_dynamics_terms", puma560_status_message);
    const Vec6 a = qdd_d + kp_ * (q_d_ - q) + kv_ * (qd_d_ - qd_est_);
    const Vec6 tau_pd = Eigen::Map<const RowMat6>(H) * a;     // the direction it pushes
    Vec6 tau = tau_pd + Eigen::Map<const Vec6>(cq) + friction_.torque(qd_est_, tau_pd) +
               Eigen::Map<const Vec6>(g) - ps.J.transpose() * ft_f_;
    if (!tau.allFinite()) return stop("commanded torque is NaN or Inf");
    out.tau = tau.cwiseMax(-tau_limit_).cwiseMin(tau_limit_);
    std::string why;
    if (!torque_monitor_.update(out.tau, why)) return stop(why);

    double T = 0.0, V = 0.0;
    dbh_energy(&dcfg_, &ds_, &T, &V);
    out.energy = T + V;
    out.port_work = port_work_;
    out.dissipated = port_work_ - (T + V + box_energy - stored0_);
    if (out.dissipated < -passivity_limit_)
        return stop("passivity observer: the display generated " +
                    std::to_string(-out.dissipated) + " J (safety.passivity_limit " +
                    std::to_string(passivity_limit_) + " J): the virtual dumbbell's mass or "
                    "inertia, or a virtual box's stiffness (dumbbell.k_box, k_angle_box), is "
                    "beyond what this sample rate and these gains render");
}

}  // namespace servo
