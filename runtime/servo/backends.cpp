// The model-call seam: our C, CasADi's generated C and CasADi's C++ API behind the
// interfaces of backends.hpp.
#include "backends.hpp"

#include "servo.hpp"

#include <algorithm>
#include <stdexcept>

extern "C" {
#include "puma560_casadi.h"
#include "torus_casadi.h"
}

#include "backends_function.hpp"

namespace servo {

namespace detail {

#include "hapgen_guard_codes.h"   // HAPGEN_GUARD_CODES, written by CMake from the specs

const hapgen_guard_codes &guard_codes(const std::string &name)
{
    for (const auto &g : HAPGEN_GUARD_CODES)
        if (name == g.name) return g;
    throw std::runtime_error("no guard codes for " + name + " in this build (its spec has no "
                             "such function: rebuild after hapgen regenerate)");
}

std::string chosen_backend(const Config &cfg, const std::string &model)
{
    const std::string key = "backend." + model, name = cfg.str(key);
    const auto &names = backend_names();
    if (std::find(names.begin(), names.end(), name) == names.end())
        throw std::runtime_error("config key " + key + " must be c, casadi_c or casadi, got " +
                                 name);
    return name;
}

}  // namespace detail

namespace {

using detail::GeneratedEntry;
using detail::KernelSource;
using detail::ModelFunction;
using detail::chosen_backend;

// -- our generated C: direct calls ----------------------------------------------------------

class OurPuma final : public PumaModel {
public:
    const char *backend() const override { return "c"; }
    int pose(const puma560_params *p, const double q[6], double T[16], double J[36]) override
    {
        return puma560_pose(p, q, T, J);
    }
    int fkine(const puma560_params *p, const double q[6], double T[16]) override
    {
        return puma560_fkine(p, q, T);
    }
    int forward_dynamics(const puma560_params *p, const double q[6], const double qd[6],
                         const double tau[6], const double F_r[6], double qdd[6]) override
    {
        return puma560_forward_dynamics(p, q, qd, tau, F_r, qdd);
    }
    int inertia(const puma560_params *p, const double q[6], double H[36]) override
    {
        return puma560_inertia(p, q, H);
    }
    int gravity(const puma560_params *p, const double q[6], double g[6]) override
    {
        return puma560_gravity(p, q, g);
    }
    int friction(const puma560_params *p, const double qd[6], double f[6]) override
    {
        return puma560_friction(p, qd, f);
    }
    int coriolis_vector(const puma560_params *p, const double q[6], const double qd[6],
                        double c[6]) override
    {
        return puma560_coriolis_vector(p, q, qd, c);
    }
    int dynamics_terms(const puma560_params *p, const double q[6], const double qd[6],
                       double H[36], double c[6], double g[6]) override
    {
        return puma560_dynamics_terms(p, q, qd, H, c, g);
    }
};

class OurTorus final : public TorusModel {
public:
    const char *backend() const override { return "c"; }
    int position(const torus_params *p, const double th[2], double E[3]) override
    {
        return torus_position(p, th, E);
    }
    int frame(const torus_params *p, const double th[2], double R[9]) override
    {
        return torus_frame(p, th, R);
    }
    int impedance_terms(const torus_params *p, const double x[3], double th[2], double xvd[3],
                        double R[9], double S[36], double Je[36]) override
    {
        return torus_impedance_terms(p, x, th, xvd, R, S, Je);
    }
};

constexpr size_t PUMA_PARAMS = sizeof(puma560_params) / sizeof(double);
constexpr size_t TORUS_PARAMS = sizeof(torus_params) / sizeof(double);
static_assert(sizeof(puma560_params) == PUMA_PARAMS * sizeof(double),
              "puma560_params must be plain doubles: it is CasADi's parameter vector p");
static_assert(sizeof(torus_params) == TORUS_PARAMS * sizeof(double),
              "torus_params must be plain doubles: it is CasADi's parameter vector p");

class CasadiPuma final : public PumaModel {
public:
    CasadiPuma(const KernelSource &k, const std::string &backend)
        : backend_(backend),
          pose_(k("pose"), "puma560_pose", {6}, {16, 36}, PUMA_PARAMS),
          fkine_(k("fkine"), "puma560_fkine", {6}, {16}, PUMA_PARAMS),
          fd_(k("forward_dynamics"), "puma560_forward_dynamics", {6, 6, 6, 6}, {6}, PUMA_PARAMS),
          inertia_(k("inertia"), "puma560_inertia", {6}, {36}, PUMA_PARAMS),
          gravity_(k("gravity"), "puma560_gravity", {6}, {6}, PUMA_PARAMS),
          friction_(k("friction"), "puma560_friction", {6}, {6}, PUMA_PARAMS),
          cqd_(k("coriolis_vector"), "puma560_coriolis_vector", {6, 6}, {6}, PUMA_PARAMS),
          terms_(k("dynamics_terms"), "puma560_dynamics_terms", {6, 6}, {36, 6, 6}, PUMA_PARAMS)
    {
    }
    const char *backend() const override { return backend_.c_str(); }
    int pose(const puma560_params *p, const double q[6], double T[16], double J[36]) override
    {
        return pose_({q}, p, {T, J});
    }
    int fkine(const puma560_params *p, const double q[6], double T[16]) override
    {
        return fkine_({q}, p, {T});
    }
    int forward_dynamics(const puma560_params *p, const double q[6], const double qd[6],
                         const double tau[6], const double F_r[6], double qdd[6]) override
    {
        return fd_({q, qd, tau, F_r}, p, {qdd});
    }
    int inertia(const puma560_params *p, const double q[6], double H[36]) override
    {
        return inertia_({q}, p, {H});
    }
    int gravity(const puma560_params *p, const double q[6], double g[6]) override
    {
        return gravity_({q}, p, {g});
    }
    int friction(const puma560_params *p, const double qd[6], double f[6]) override
    {
        return friction_({qd}, p, {f});
    }
    int coriolis_vector(const puma560_params *p, const double q[6], const double qd[6],
                        double c[6]) override
    {
        return cqd_({q, qd}, p, {c});
    }
    int dynamics_terms(const puma560_params *p, const double q[6], const double qd[6],
                       double H[36], double c[6], double g[6]) override
    {
        return terms_({q, qd}, p, {H, c, g});
    }

private:
    std::string backend_;
    ModelFunction pose_, fkine_, fd_, inertia_, gravity_, friction_, cqd_, terms_;
};

class CasadiTorus final : public TorusModel {
public:
    CasadiTorus(const KernelSource &k, const std::string &backend)
        : backend_(backend),
          position_(k("position"), "torus_position", {2}, {3}, TORUS_PARAMS),
          frame_(k("frame"), "torus_frame", {2}, {9}, TORUS_PARAMS),
          terms_(k("impedance_terms"), "torus_impedance_terms", {3}, {2, 3, 9, 36, 36},
                 TORUS_PARAMS)
    {
    }
    const char *backend() const override { return backend_.c_str(); }
    int position(const torus_params *p, const double th[2], double E[3]) override
    {
        return position_({th}, p, {E});
    }
    int frame(const torus_params *p, const double th[2], double R[9]) override
    {
        return frame_({th}, p, {R});
    }
    int impedance_terms(const torus_params *p, const double x[3], double th[2], double xvd[3],
                        double R[9], double S[36], double Je[36]) override
    {
        return terms_({x}, p, {th, xvd, R, S, Je});
    }

private:
    std::string backend_;
    ModelFunction position_, frame_, terms_;
};


}  // namespace

const std::vector<std::string> &backend_names()
{
    static const std::vector<std::string> names = {"c", "casadi_c", "casadi"};
    return names;
}

bool backend_available(const std::string &name)
{
#ifdef HAPGEN_WITH_CASADI
    return name == "c" || name == "casadi_c" || name == "casadi";
#else
    return name == "c" || name == "casadi_c";
#endif
}

PumaModel &our_puma()
{
    static OurPuma ours;
    return ours;
}

std::unique_ptr<PumaModel> make_puma_model(const Config &cfg)
{
    const std::string b = chosen_backend(cfg, "puma560");
    if (b == "c") return std::make_unique<OurPuma>();
    const KernelSource k(cfg, "puma560", b,
                         {HAPGEN_GENERATED(puma560_pose_ca), HAPGEN_GENERATED(puma560_fkine_ca),
                          HAPGEN_GENERATED(puma560_forward_dynamics_ca),
                          HAPGEN_GENERATED(puma560_inertia_ca),
                          HAPGEN_GENERATED(puma560_gravity_ca),
                          HAPGEN_GENERATED(puma560_friction_ca),
                          HAPGEN_GENERATED(puma560_coriolis_vector_ca),
                          HAPGEN_GENERATED(puma560_dynamics_terms_ca)});
    return std::make_unique<CasadiPuma>(k, b);
}

std::unique_ptr<TorusModel> make_torus_model(const Config &cfg)
{
    const std::string b = chosen_backend(cfg, "torus");
    if (b == "c") return std::make_unique<OurTorus>();
    const KernelSource k(cfg, "torus", b,
                         {HAPGEN_GENERATED(torus_position_ca), HAPGEN_GENERATED(torus_frame_ca),
                          HAPGEN_GENERATED(torus_impedance_terms_ca)});
    return std::make_unique<CasadiTorus>(k, b);
}

}  // namespace servo
