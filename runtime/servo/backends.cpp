// The model-call seam: our C, CasADi's generated C and CasADi's C++ API behind the
// interfaces of backends.hpp.
#include "backends.hpp"

#include "backends_kernel.hpp"
#include "servo.hpp"

#include <algorithm>
#include <cstring>
#include <initializer_list>
#include <stdexcept>

extern "C" {
#include "puma560_casadi.h"
#include "torus_casadi.h"
}

#ifndef HAPGEN_GENERATED_DIR
#define HAPGEN_GENERATED_DIR "generated"
#endif

namespace servo {

namespace {

struct hapgen_guard_codes {
    const char *name;       // <model>_<function>
    int n;                  // entries of the CasADi `guard` output
    int codes[16];          // status code of each, spec order
};
#include "hapgen_guard_codes.h"   // HAPGEN_GUARD_CODES, written by CMake from the specs

const hapgen_guard_codes &guard_codes(const std::string &name)
{
    for (const auto &g : HAPGEN_GUARD_CODES)
        if (name == g.name) return g;
    throw std::runtime_error("no guard codes for " + name + " in this build (its spec has no "
                             "such function: rebuild after hapgen regenerate)");
}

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

// -- a CasADi function, either kind ---------------------------------------------------------

// CasADi's generated C: the entry points of one function, from <model>_casadi.h.
struct GeneratedEntry {
    const char *name;
    int (*eval)(const casadi_real **, casadi_real **, casadi_int *, casadi_real *, int);
    int (*work)(casadi_int *, casadi_int *, casadi_int *, casadi_int *);
    int (*checkout)(void);
    void (*release)(int);
    void (*incref)(void);
    void (*decref)(void);
    casadi_int (*n_in)(void);
    casadi_int (*n_out)(void);
    const casadi_int *(*sparsity_in)(casadi_int);
    const casadi_int *(*sparsity_out)(casadi_int);
};
#define HAPGEN_GENERATED(f)                                                                  \
    GeneratedEntry                                                                          \
    {                                                                                       \
        #f, f, f##_work, f##_checkout, f##_release, f##_incref, f##_decref, f##_n_in,        \
            f##_n_out, f##_sparsity_in, f##_sparsity_out                                    \
    }

// Shape of a dense CasADi sparsity pattern (compressed: {nrow, ncol, 1} is dense).
std::pair<long, long> dense_shape(const casadi_int *sp, const std::string &what)
{
    const long rows = static_cast<long>(sp[0]), cols = static_cast<long>(sp[1]);
    const bool dense = sp[2] == 1 || static_cast<long>(sp[2 + cols]) == rows * cols;
    if (!dense) throw std::runtime_error(what + " is sparse; the servo loop needs dense arrays");
    return {rows, cols};
}

class GeneratedKernel final : public Kernel {
public:
    explicit GeneratedKernel(const GeneratedEntry &e) : e_(e)
    {
        name = e.name;
        e_.incref();
        casadi_int sa, sr, si, sw;
        if (e_.work(&sa, &sr, &si, &sw)) throw std::runtime_error(name + "_work failed");
        sz_arg = static_cast<size_t>(sa);
        sz_res = static_cast<size_t>(sr);
        iw_.assign(static_cast<size_t>(si), 0);
        w_.assign(static_cast<size_t>(sw), 0.0);
        for (casadi_int i = 0; i < e_.n_in(); ++i)
            in_shape.push_back(dense_shape(e_.sparsity_in(i), name + " input " + std::to_string(i)));
        for (casadi_int i = 0; i < e_.n_out(); ++i)
            out_shape.push_back(dense_shape(e_.sparsity_out(i), name + " output " + std::to_string(i)));
        mem_ = e_.checkout();
    }
    ~GeneratedKernel() override
    {
        e_.release(mem_);
        e_.decref();
    }
    int eval(const double **arg, double **res) override
    {
        return e_.eval(arg, res, iw_.data(), w_.data(), mem_);
    }

private:
    GeneratedEntry e_;
    std::vector<casadi_int> iw_;
    std::vector<double> w_;
    int mem_ = 0;
};


constexpr int CASADI_EVAL_FAILED = 1000;   // the kernel itself returned non-zero

// One model function on a kernel, with our C's convention: row-major arrays, the
// parameter struct, a status code, nothing written unless the status is 0.
class ModelFunction {
public:
    // in_sizes / out_sizes: element counts of the spec's inputs and outputs; n_params:
    // doubles in the parameter struct.
    ModelFunction(std::unique_ptr<Kernel> k, const std::string &spec_name,
                  std::initializer_list<long> in_sizes, std::initializer_list<long> out_sizes,
                  size_t n_params)
        : k_(std::move(k)), guards_(guard_codes(spec_name))
    {
        const std::string what = "CasADi function " + k_->name + " (for " + spec_name + ")";
        n_in_ = in_sizes.size();
        n_out_ = out_sizes.size();
        const size_t n_guard_out = guards_.n > 0 ? 1 : 0;
        if (k_->in_shape.size() != n_in_ + 1 || k_->out_shape.size() != n_out_ + n_guard_out)
            throw std::runtime_error(what + " has " + std::to_string(k_->in_shape.size()) +
                                     " inputs and " + std::to_string(k_->out_shape.size()) +
                                     " outputs; expected " + std::to_string(n_in_ + 1) + " and " +
                                     std::to_string(n_out_ + n_guard_out));
        auto size = [](const std::pair<long, long> &s) { return s.first * s.second; };
        size_t i = 0;
        for (long n : in_sizes) check_size(what, "input", i, size(k_->in_shape[i]), n), ++i;
        check_size(what, "input", i, size(k_->in_shape[i]), static_cast<long>(n_params));
        i = 0;
        for (long n : out_sizes) check_size(what, "output", i, size(k_->out_shape[i]), n), ++i;
        if (n_guard_out) check_size(what, "output", i, size(k_->out_shape[i]), guards_.n);
        arg_.assign(std::max(k_->sz_arg, n_in_ + 1), nullptr);
        res_.assign(std::max(k_->sz_res, n_out_ + n_guard_out), nullptr);
        for (size_t j = 0; j < n_in_; ++j)
            in_buf_.emplace_back(static_cast<size_t>(size(k_->in_shape[j])));
        for (size_t j = 0; j < n_out_; ++j)
            out_buf_.emplace_back(static_cast<size_t>(size(k_->out_shape[j])));
        guard_buf_.assign(static_cast<size_t>(std::max(guards_.n, 1)), 0.0);
        for (size_t j = 0; j < n_out_; ++j) res_[j] = out_buf_[j].data();
        if (n_guard_out) res_[n_out_] = guard_buf_.data();
    }

    int operator()(std::initializer_list<const double *> in, const void *params,
                   std::initializer_list<double *> out)
    {
        size_t j = 0;
        for (const double *x : in) {          // row-major -> CasADi's column-major
            const auto [r, c] = k_->in_shape[j];
            if (r > 1 && c > 1) {
                transpose(x, in_buf_[j].data(), c, r);
                arg_[j] = in_buf_[j].data();
            } else {
                arg_[j] = x;
            }
            ++j;
        }
        arg_[n_in_] = static_cast<const double *>(params);
        if (k_->eval(arg_.data(), res_.data())) return CASADI_EVAL_FAILED;
        for (int g = 0; g < guards_.n; ++g)
            if (!(guard_buf_[g] > 0.0)) return guards_.codes[g];
        j = 0;
        for (double *y : out) {               // column-major -> row-major
            const auto [r, c] = k_->out_shape[j];
            if (r > 1 && c > 1)
                transpose(out_buf_[j].data(), y, r, c);
            else
                std::memcpy(y, out_buf_[j].data(), sizeof(double) * out_buf_[j].size());
            ++j;
        }
        return 0;
    }

private:
    // src is rows x cols column-major; dst gets it row-major
    static void transpose(const double *src, double *dst, long rows, long cols)
    {
        for (long i = 0; i < rows; ++i)
            for (long k = 0; k < cols; ++k) dst[i * cols + k] = src[k * rows + i];
    }
    static void check_size(const std::string &what, const char *kind, size_t i, long got,
                           long want)
    {
        if (got != want)
            throw std::runtime_error(what + ": " + kind + " " + std::to_string(i) + " has " +
                                     std::to_string(got) + " elements, expected " +
                                     std::to_string(want));
    }
    std::unique_ptr<Kernel> k_;
    const hapgen_guard_codes &guards_;
    size_t n_in_ = 0, n_out_ = 0;
    std::vector<const double *> arg_;
    std::vector<double *> res_;
    std::vector<std::vector<double>> in_buf_, out_buf_;
    std::vector<double> guard_buf_;
};

// The kernels of one model, from either CasADi backend.
class KernelSource {
public:
    KernelSource(const Config &cfg, const std::string &model, const std::string &backend,
                 std::initializer_list<GeneratedEntry> generated)
        : model_(model), backend_(backend), generated_(generated)
    {
        dir_ = cfg.str("backend.casadi_dir");
        if (dir_.empty()) dir_ = std::string(HAPGEN_GENERATED_DIR) + "/" + model + "/casadi";
    }
    // the kernel of <model>_<function>_ca
    std::unique_ptr<Kernel> operator()(const std::string &function) const
    {
        const std::string name = model_ + "_" + function + "_ca";
        if (backend_ == "casadi_c") {
            for (const auto &e : generated_)
                if (name == e.name) return std::make_unique<GeneratedKernel>(e);
            throw std::runtime_error("CasADi's generated C has no " + name);
        }
#ifdef HAPGEN_WITH_CASADI
        return load_casadi_kernel(dir_ + "/" + name + ".casadi");
#else
        throw std::runtime_error("backend." + model_ + " = casadi needs CasADi's C++ library, "
                                 "and this executable was built without it (CMake did not find "
                                 "casadi-config.cmake: install the casadi wheel, or pass "
                                 "-Dcasadi_DIR=<site-packages>/casadi/cmake, and rebuild)");
#endif
    }

private:
    std::string model_, backend_, dir_;
    std::vector<GeneratedEntry> generated_;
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
          cqd_(k("coriolis_vector"), "puma560_coriolis_vector", {6, 6}, {6}, PUMA_PARAMS)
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

private:
    std::string backend_;
    ModelFunction pose_, fkine_, fd_, inertia_, gravity_, friction_, cqd_;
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

std::string chosen_backend(const Config &cfg, const std::string &model)
{
    const std::string key = "backend." + model, name = cfg.str(key);
    const auto &names = backend_names();
    if (std::find(names.begin(), names.end(), name) == names.end())
        throw std::runtime_error("config key " + key + " must be c, casadi_c or casadi, got " +
                                 name);
    return name;
}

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
                          HAPGEN_GENERATED(puma560_coriolis_vector_ca)});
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
