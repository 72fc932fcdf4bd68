// The model-call seam of the servo loop: the functions of the generated models the loop
// calls, behind one small interface per model, with three implementations (config keys
// backend.puma560, backend.torus):
//   "c"         our generated C (puma560_*, torus_*), called directly: the default;
//   "casadi_c"  CasADi's generated C of the same functions (<model>_<f>_ca, its
//               casadi_f(arg, res, iw, w, mem) API), work arrays sized once from *_work;
//   "casadi"    the saved .casadi Functions loaded through CasADi's C++ API
//               (casadi::Function::load), called on raw pointers with preallocated work
//               arrays and checked-out memory; only if built with CasADi's C++ library
//               (HAPGEN_WITH_CASADI), otherwise asking for it is a clear error.
// Every implementation has our C's convention: row-major arrays, the model's parameter
// struct, a status code (0 ok; the code of the first guard that fails; 1000 if CasADi's
// evaluation itself returns non-zero, which these SX Functions never do) and, on a
// non-zero status, nothing written.  All allocation happens at construction; a call
// allocates nothing.  One instance per consumer (controller, plant, ...): an instance's
// work arrays are not shared between threads.
#pragma once

#include <memory>
#include <string>
#include <vector>

extern "C" {
#include "puma560.h"
#include "torus.h"
}

namespace servo {

class Config;

// The PUMA 560 functions the loop uses (signatures of generated/puma560/puma560.h).
class PumaModel {
public:
    virtual ~PumaModel() = default;
    virtual const char *backend() const = 0;
    virtual int pose(const puma560_params *p, const double q[6], double T[16],
                     double J_r[36]) = 0;
    virtual int fkine(const puma560_params *p, const double q[6], double T[16]) = 0;
    virtual int forward_dynamics(const puma560_params *p, const double q[6], const double qd[6],
                                 const double tau[6], const double F_r[6], double qdd[6]) = 0;
    virtual int inertia(const puma560_params *p, const double q[6], double H[36]) = 0;
    virtual int gravity(const puma560_params *p, const double q[6], double g[6]) = 0;
    virtual int friction(const puma560_params *p, const double qd[6], double f[6]) = 0;
    virtual int coriolis_vector(const puma560_params *p, const double q[6], const double qd[6],
                                double Cqd[6]) = 0;
    // H, C qd and g in one call (puma560_dynamics_terms): what computed torque needs
    virtual int dynamics_terms(const puma560_params *p, const double q[6], const double qd[6],
                               double H[36], double Cqd[6], double g[6]) = 0;
};

// The torus functions the loop uses (generated/torus/torus.h).
class TorusModel {
public:
    virtual ~TorusModel() = default;
    virtual const char *backend() const = 0;
    virtual int position(const torus_params *p, const double theta[2], double E[3]) = 0;
    virtual int frame(const torus_params *p, const double theta[2], double R_v[9]) = 0;
    virtual int impedance_terms(const torus_params *p, const double x_r[3], double theta[2],
                                double x_vd[3], double R_v[9], double S[36],
                                double J_e[36]) = 0;
};

// The backend names ("c", "casadi_c", "casadi") and whether this build has each.
const std::vector<std::string> &backend_names();
bool backend_available(const std::string &name);

// A new instance of the backend the config names for the model (backend.puma560,
// backend.torus); throws std::runtime_error naming the key, the backend and what is
// missing (an unknown name, a build without CasADi's C++ library, an unreadable .casadi
// file, a function whose sizes are not the model's).  The .casadi files are read from
// backend.casadi_dir (default: this build's casadi/<model>, which CMake expands from
// generated/<model>/casadi/<model>_functions.casadi.tar.gz).
std::unique_ptr<PumaModel> make_puma_model(const Config &cfg);
std::unique_ptr<TorusModel> make_torus_model(const Config &cfg);

// Our C, for code that needs a model before any config exists.
PumaModel &our_puma();

}  // namespace servo
