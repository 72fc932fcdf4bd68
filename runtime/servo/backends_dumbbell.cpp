// The dumbbell's functions on the CasADi backends, as the hybrid module's table (dbh_model);
// see backends_dumbbell.hpp.
#include "backends_dumbbell.hpp"

#include <array>

extern "C" {
#include "dumbbell_casadi.h"
}

#include "backends_function.hpp"

namespace servo {

namespace {

using detail::GeneratedEntry;
using detail::KernelSource;
using detail::ModelFunction;

constexpr size_t PARAMS = sizeof(dumbbell_params) / sizeof(double);
static_assert(sizeof(dumbbell_params) == PARAMS * sizeof(double),
              "dumbbell_params must be plain doubles: it is CasADi's parameter vector p");
constexpr long ROT = 9;   // the 3x3 rotation input (transposed to CasADi's column-major)

class OurDumbbell final : public DumbbellModel {
public:
    const char *backend() const override { return "c"; }
    const dbh_model *table() const override { return dbh_our_model(); }
};

// One constraint mode's speeds, project, accel and rhs (nv independent speeds; the contact
// modes' rhs has the contact force output too).
struct ModeFunctions {
    ModeFunctions(const KernelSource &k, const std::string &mode, long nv, bool contact)
        : speeds(k(mode + "_speeds"), "dumbbell_" + mode + "_speeds", {ROT, nv}, {8}, PARAMS),
          project(k(mode + "_project"), "dumbbell_" + mode + "_project", {ROT, 8}, {nv, 8},
                  PARAMS),
          accel(k(mode + "_accel"), "dumbbell_" + mode + "_accel", {ROT, nv, 3, 3}, {nv},
                PARAMS),
          rhs(make_rhs(k, mode, nv, contact))
    {
    }
    static ModelFunction make_rhs(const KernelSource &k, const std::string &mode, long nv,
                                  bool contact)
    {
        const std::string f = mode + "_rhs", spec = "dumbbell_" + f;
        if (contact) return ModelFunction(k(f), spec, {ROT, nv, 3, 3}, {nv, 8, 6}, PARAMS);
        return ModelFunction(k(f), spec, {ROT, nv, 3, 3}, {nv, 8}, PARAMS);
    }
    ModelFunction speeds, project, accel, rhs;
};

class CasadiDumbbell final : public DumbbellModel {
public:
    CasadiDumbbell(const KernelSource &k, const std::string &backend)
        : backend_(backend),
          w1_constraints_(k("sliding_w1_constraints"), "dumbbell_sliding_w1_constraints",
                          {ROT, 3, 8}, {1, 8, 1}, PARAMS),
          w2_constraints_(k("sliding_w2_constraints"), "dumbbell_sliding_w2_constraints",
                          {ROT, 3, 8}, {1, 8, 1}, PARAMS),
          energy_(k("energy"), "dumbbell_energy", {ROT, 3, 8}, {1, 1}, PARAMS),
          heights_(k("contact_heights"), "dumbbell_contact_heights", {ROT, 3}, {2}, PARAMS),
          rotation_(k("rotation_quaternion"), "dumbbell_rotation_quaternion", {4}, {ROT},
                    PARAMS),
          rates_(k("quaternion_rates"), "dumbbell_quaternion_rates", {4, 3}, {4}, PARAMS)
    {
        static const struct { const char *name; long nv; bool contact; } modes[DBH_N_MODES] = {
            {"free", 8, false},      {"rigid", 6, false},       {"locked", 6, false},
            {"sliding_w1", 7, true}, {"sliding_w2", 7, true},   {"sliding_both", 6, true},
            {"rolling_w1", 5, true}, {"rolling_w2", 5, true},   {"rolling_both", 3, true}};
        for (int m = 0; m < DBH_N_MODES; ++m)
            modes_[m] = std::make_unique<ModeFunctions>(k, modes[m].name, modes[m].nv,
                                                        modes[m].contact);
        table_.ctx = this;
#define HAPGEN_FREE_MODE(M, n)                                                               \
    table_.n##_speeds = speeds<DBH_MODE_##M>, table_.n##_project = project<DBH_MODE_##M>,    \
    table_.n##_accel = accel<DBH_MODE_##M>, table_.n##_rhs = free_rhs<DBH_MODE_##M>;
#define HAPGEN_CONTACT_MODE(M, n)                                                            \
    table_.n##_speeds = speeds<DBH_MODE_##M>, table_.n##_project = project<DBH_MODE_##M>,    \
    table_.n##_accel = accel<DBH_MODE_##M>, table_.n##_rhs = contact_rhs<DBH_MODE_##M>;
        HAPGEN_FREE_MODE(FREE, free)
        HAPGEN_FREE_MODE(RIGID, rigid)
        HAPGEN_FREE_MODE(LOCKED, locked)
        HAPGEN_CONTACT_MODE(SLIDING_W1, sliding_w1)
        HAPGEN_CONTACT_MODE(SLIDING_W2, sliding_w2)
        HAPGEN_CONTACT_MODE(SLIDING_BOTH, sliding_both)
        HAPGEN_CONTACT_MODE(ROLLING_W1, rolling_w1)
        HAPGEN_CONTACT_MODE(ROLLING_W2, rolling_w2)
        HAPGEN_CONTACT_MODE(ROLLING_BOTH, rolling_both)
#undef HAPGEN_FREE_MODE
#undef HAPGEN_CONTACT_MODE
        table_.sliding_w1_constraints = w1_constraints;
        table_.sliding_w2_constraints = w2_constraints;
        table_.energy = energy;
        table_.contact_heights = contact_heights;
        table_.rotation_quaternion = rotation_quaternion;
        table_.quaternion_rates = quaternion_rates;
    }
    const char *backend() const override { return backend_.c_str(); }
    const dbh_model *table() const override { return &table_; }

private:
    static CasadiDumbbell &self(void *ctx) { return *static_cast<CasadiDumbbell *>(ctx); }
    template <int M>
    static int speeds(void *ctx, const dumbbell_params *p, const double *rot, const double *v,
                      double *u)
    {
        return self(ctx).modes_[M]->speeds({rot, v}, p, {u});
    }
    template <int M>
    static int project(void *ctx, const dumbbell_params *p, const double *rot, const double *u,
                       double *v, double *u_plus)
    {
        return self(ctx).modes_[M]->project({rot, u}, p, {v, u_plus});
    }
    template <int M>
    static int accel(void *ctx, const dumbbell_params *p, const double *rot, const double *v,
                     const double *f, const double *mo, double *vd)
    {
        return self(ctx).modes_[M]->accel({rot, v, f, mo}, p, {vd});
    }
    template <int M>
    static int free_rhs(void *ctx, const dumbbell_params *p, const double *rot, const double *v,
                        const double *f, const double *mo, double *vd, double *ud)
    {
        return self(ctx).modes_[M]->rhs({rot, v, f, mo}, p, {vd, ud});
    }
    template <int M>
    static int contact_rhs(void *ctx, const dumbbell_params *p, const double *rot,
                           const double *v, const double *f, const double *mo, double *vd,
                           double *ud, double *cf)
    {
        return self(ctx).modes_[M]->rhs({rot, v, f, mo}, p, {vd, ud, cf});
    }
    static int w1_constraints(void *ctx, const dumbbell_params *p, const double *rot,
                              const double *pos, const double *u, double *gap, double *A,
                              double *res)
    {
        return self(ctx).w1_constraints_({rot, pos, u}, p, {gap, A, res});
    }
    static int w2_constraints(void *ctx, const dumbbell_params *p, const double *rot,
                              const double *pos, const double *u, double *gap, double *A,
                              double *res)
    {
        return self(ctx).w2_constraints_({rot, pos, u}, p, {gap, A, res});
    }
    static int energy(void *ctx, const dumbbell_params *p, const double *rot, const double *pos,
                      const double *u, double *T, double *V)
    {
        return self(ctx).energy_({rot, pos, u}, p, {T, V});
    }
    static int contact_heights(void *ctx, const dumbbell_params *p, const double *rot,
                               const double *pos, double *h)
    {
        return self(ctx).heights_({rot, pos}, p, {h});
    }
    static int rotation_quaternion(void *ctx, const dumbbell_params *p, const double *quat,
                                   double *rot)
    {
        return self(ctx).rotation_({quat}, p, {rot});
    }
    static int quaternion_rates(void *ctx, const dumbbell_params *p, const double *quat,
                                const double *omega, double *quat_dot)
    {
        return self(ctx).rates_({quat, omega}, p, {quat_dot});
    }

    std::string backend_;
    std::array<std::unique_ptr<ModeFunctions>, DBH_N_MODES> modes_;
    ModelFunction w1_constraints_, w2_constraints_, energy_, heights_, rotation_, rates_;
    dbh_model table_{};
};

#define HAPGEN_MODE_ENTRIES(m)                                                               \
    HAPGEN_GENERATED(dumbbell_##m##_speeds_ca), HAPGEN_GENERATED(dumbbell_##m##_project_ca), \
        HAPGEN_GENERATED(dumbbell_##m##_accel_ca), HAPGEN_GENERATED(dumbbell_##m##_rhs_ca)

}  // namespace

std::unique_ptr<DumbbellModel> make_dumbbell_model(const Config &cfg)
{
    const std::string b = detail::chosen_backend(cfg, "dumbbell");
    if (b == "c") return std::make_unique<OurDumbbell>();
    const KernelSource k(
        cfg, "dumbbell", b,
        {HAPGEN_MODE_ENTRIES(free), HAPGEN_MODE_ENTRIES(rigid), HAPGEN_MODE_ENTRIES(locked),
         HAPGEN_MODE_ENTRIES(sliding_w1), HAPGEN_MODE_ENTRIES(sliding_w2),
         HAPGEN_MODE_ENTRIES(sliding_both), HAPGEN_MODE_ENTRIES(rolling_w1),
         HAPGEN_MODE_ENTRIES(rolling_w2), HAPGEN_MODE_ENTRIES(rolling_both),
         HAPGEN_GENERATED(dumbbell_sliding_w1_constraints_ca),
         HAPGEN_GENERATED(dumbbell_sliding_w2_constraints_ca),
         HAPGEN_GENERATED(dumbbell_energy_ca), HAPGEN_GENERATED(dumbbell_contact_heights_ca),
         HAPGEN_GENERATED(dumbbell_rotation_quaternion_ca),
         HAPGEN_GENERATED(dumbbell_quaternion_rates_ca)});
    return std::make_unique<CasadiDumbbell>(k, b);
}

}  // namespace servo
