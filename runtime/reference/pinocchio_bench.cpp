/*
 * Pinocchio (C++) timing of the robot dynamics the generated code computes, for
 * codegen/bench/peers_bench.py: the peer "Pinocchio C++" of `hapgen bench --report`.
 *
 *     pinocchio_bench MODEL_FILE REPS < points
 *
 * MODEL_FILE (written by codegen/bench/peers_bench.py from a DHRobot): whitespace-separated
 * numbers
 *     n
 *     per joint i = 1..n: placement of joint frame i in joint frame i-1 (R row-major 9, p 3,
 *         m), mass (kg), COM (3, m) and inertia about the COM (xx yy zz xy yz xz, kg m^2) in
 *         joint frame i axes, armature (kg m^2), friction B+ B- Tc+ Tc- (N m s/rad, N m)
 *     flange placement in joint frame n (R 9, p 3)
 *     g0 (m/s^2, along -z0), v_s (rad/s)
 * Each stdin line is "FUNCTION x_1 ... x_(3n+6)" with x = [q; qd; qdd or tau; F_r]; for
 * each, one JSON line: median, fastest and slowest of 15 batches of REPS calls (after one
 * untimed batch), ns per call, and the outputs at x.  FUNCTION is one of
 * inverse_dynamics (rnea with the flange wrench as an external force, plus friction),
 * coriolis_vector (rnea at qdd = 0 on the model without gravity), gravity
 * (computeGeneralizedGravity), inertia (crba, lower triangle filled), forward_dynamics
 * (aba on tau - friction, the flange wrench as an external force), nonlinear_effects
 * (nonLinearEffects: C qd + g), inverse_dynamics_derivatives (computeRNEADerivatives with
 * the flange wrench, friction's derivative added: dtau/dq then dtau/dqd) and
 * forward_dynamics_derivatives (computeABADerivatives on tau - friction: dqdd/dq,
 * dqdd/dqd with friction's derivative, Minv with its lower triangle filled), one after
 * the other in the storage order of Pinocchio's Data (H column-major, the derivatives
 * row-major).
 */
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <fstream>
#include <iostream>
#include <sstream>
#include <string>
#include <vector>

#include "pinocchio/algorithm/aba-derivatives.hpp"
#include "pinocchio/algorithm/aba.hpp"
#include "pinocchio/algorithm/crba.hpp"
#include "pinocchio/algorithm/rnea-derivatives.hpp"
#include "pinocchio/algorithm/rnea.hpp"
#include "pinocchio/multibody.hpp"

namespace pin = pinocchio;
using Vec = Eigen::VectorXd;

struct Robot {
  pin::Model model, model0;          // model0: the same without gravity
  pin::SE3 flange;
  Vec B_pos, B_neg, Tc_pos, Tc_neg;
  double v_s = 1e-3;
};

static bool read_robot(const char *path, Robot &r) {
  std::ifstream in(path);
  int n = 0;
  if (!(in >> n) || n < 1) return false;
  r.B_pos.resize(n); r.B_neg.resize(n); r.Tc_pos.resize(n); r.Tc_neg.resize(n);
  Vec armature(n);
  pin::JointIndex parent = 0;
  for (int i = 0; i < n; ++i) {
    Eigen::Matrix3d R, I;
    Eigen::Vector3d p, c;
    double m, xx, yy, zz, xy, yz, xz;
    for (int k = 0; k < 9; ++k) in >> R(k / 3, k % 3);
    in >> p(0) >> p(1) >> p(2) >> m >> c(0) >> c(1) >> c(2) >> xx >> yy >> zz >> xy >> yz >> xz;
    in >> armature(i) >> r.B_pos(i) >> r.B_neg(i) >> r.Tc_pos(i) >> r.Tc_neg(i);
    I << xx, xy, xz, xy, yy, yz, xz, yz, zz;
    parent = r.model.addJoint(parent, pin::JointModelRZ(), pin::SE3(R, p),
                              "joint" + std::to_string(i + 1));
    r.model.appendBodyToJoint(parent, pin::Inertia(m, c, I), pin::SE3::Identity());
  }
  Eigen::Matrix3d R;
  Eigen::Vector3d p;
  for (int k = 0; k < 9; ++k) in >> R(k / 3, k % 3);
  double g0;
  in >> p(0) >> p(1) >> p(2) >> g0 >> r.v_s;
  if (!in) return false;
  r.flange = pin::SE3(R, p);
  r.model.armature = armature;
  r.model.gravity.linear(Eigen::Vector3d(0, 0, -g0));
  r.model0 = r.model;
  r.model0.gravity.setZero();
  return true;
}

static void friction(const Robot &r, const Vec &qd, Vec &f) {
  for (int i = 0; i < qd.size(); ++i) {
    const double t = std::tanh(qd(i) / r.v_s);
    f(i) = r.B_pos(i) * std::max(qd(i), 0.0) + r.B_neg(i) * std::min(qd(i), 0.0)
           + r.Tc_pos(i) * std::max(t, 0.0) - r.Tc_neg(i) * std::min(t, 0.0);
  }
}

static void dfriction(const Robot &r, const Vec &qd, Vec &df) {
  for (int i = 0; i < qd.size(); ++i) {
    const double t = std::tanh(qd(i) / r.v_s), sg = (qd(i) > 0) - (qd(i) < 0);
    df(i) = (r.B_pos(i) + r.B_neg(i)) / 2 + (r.B_pos(i) - r.B_neg(i)) / 2 * sg
            + (1 - t * t) / r.v_s * ((r.Tc_pos(i) - r.Tc_neg(i)) / 2
                                     + (r.Tc_pos(i) + r.Tc_neg(i)) / 2 * sg);
  }
}

int main(int argc, char **argv) {
  if (argc < 3) {
    std::fprintf(stderr, "usage: %s MODEL_FILE REPS < points\n", argv[0]);
    return 2;
  }
  Robot r;
  if (!read_robot(argv[1], r)) {
    std::fprintf(stderr, "%s: not a model file (see the header of pinocchio_bench.cpp)\n",
                 argv[1]);
    return 2;
  }
  const int reps = std::atoi(argv[2]), batches = 15;
  const int n = r.model.nv;
  pin::Data data(r.model), data0(r.model0);
  std::string line;
  while (std::getline(std::cin, line)) {
    std::istringstream ls(line);
    std::string fn;
    if (!(ls >> fn)) continue;
    Vec q(n), qd(n), x3(n), f(n), df(n), out;
    Eigen::Matrix<double, 6, 1> F_r;
    for (int i = 0; i < n; ++i) ls >> q(i);
    for (int i = 0; i < n; ++i) ls >> qd(i);
    for (int i = 0; i < n; ++i) ls >> x3(i);
    for (int i = 0; i < 6; ++i) ls >> F_r(i);
    // F_r is what the flange exerts; the environment exerts -F_r on the last body
    pin::container::aligned_vector<pin::Force> fext(r.model.njoints, pin::Force::Zero());
    const Vec zero = Vec::Zero(n);
    static const char *names[] = {"inverse_dynamics", "coriolis_vector", "gravity", "inertia",
                                  "forward_dynamics", "nonlinear_effects",
                                  "inverse_dynamics_derivatives",
                                  "forward_dynamics_derivatives"};
    int which = -1;   // resolved once: no string compare inside the timed loop
    for (int k = 0; k < 8; ++k)
      if (fn == names[k]) which = k;
    auto call = [&]() {
      if (which == 0) {
        fext.back() = -r.flange.act(pin::Force(F_r));
        friction(r, qd, f);
        out = pin::rnea(r.model, data, q, qd, x3, fext) + f;
      } else if (which == 1) {
        out = pin::rnea(r.model0, data0, q, qd, zero);
      } else if (which == 2) {
        out = pin::computeGeneralizedGravity(r.model, data, q);
      } else if (which == 3) {
        pin::crba(r.model, data, q);
        data.M.triangularView<Eigen::StrictlyLower>() =
            data.M.transpose().triangularView<Eigen::StrictlyLower>();
        out = Eigen::Map<const Vec>(data.M.data(), n * n);
      } else if (which == 4) {
        fext.back() = -r.flange.act(pin::Force(F_r));
        friction(r, qd, f);
        out = pin::aba(r.model, data, q, qd, x3 - f, fext);
      } else if (which == 5) {
        out = pin::nonLinearEffects(r.model, data, q, qd);
      } else if (which == 6) {
        fext.back() = -r.flange.act(pin::Force(F_r));
        pin::computeRNEADerivatives(r.model, data, q, qd, x3, fext);
        dfriction(r, qd, df);
        data.dtau_dv.diagonal() += df;
        out.resize(2 * n * n);
        out << Eigen::Map<const Vec>(data.dtau_dq.data(), n * n),
            Eigen::Map<const Vec>(data.dtau_dv.data(), n * n);
      } else if (which == 7) {
        fext.back() = -r.flange.act(pin::Force(F_r));
        friction(r, qd, f);
        pin::computeABADerivatives(r.model, data, q, qd, x3 - f, fext);
        data.Minv.triangularView<Eigen::StrictlyLower>() =
            data.Minv.transpose().triangularView<Eigen::StrictlyLower>();
        dfriction(r, qd, df);
        data.ddq_dv.noalias() -= data.Minv * df.asDiagonal();
        out.resize(3 * n * n);
        out << Eigen::Map<const Vec>(data.ddq_dq.data(), n * n),
            Eigen::Map<const Vec>(data.ddq_dv.data(), n * n),
            Eigen::Map<const Vec>(data.Minv.data(), n * n);
      } else {
        return false;
      }
      return true;
    };
    if (!call()) {
      std::printf("{\"function\": \"%s\", \"error\": \"unknown function\"}\n", fn.c_str());
      continue;
    }
    volatile double sink = 0.0;
    std::vector<double> ns(batches);
    for (int b = -1; b < batches; ++b) {
      const auto t0 = std::chrono::steady_clock::now();
      for (int k = 0; k < reps; ++k) {
        call();
        sink = sink + out(0);
      }
      const double dt = std::chrono::duration<double, std::nano>(
                            std::chrono::steady_clock::now() - t0).count();
      if (b >= 0) ns[b] = dt / reps;
    }
    std::sort(ns.begin(), ns.end());
    std::printf("{\"function\": \"%s\", \"ns\": %.1f, \"ns_min\": %.1f, \"ns_max\": %.1f, "
                "\"out\": [", fn.c_str(), ns[batches / 2], ns.front(), ns.back());
    for (int i = 0; i < out.size(); ++i) std::printf("%s%.17g", i ? ", " : "", out(i));
    std::printf("]}\n");
    std::fflush(stdout);
  }
  return 0;
}
