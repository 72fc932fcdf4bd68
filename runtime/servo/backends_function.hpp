// Internal to the model-call seam (backends.cpp, backends_dumbbell.cpp): one model function
// on either CasADi backend (its generated C or a loaded Function), called with our C's
// convention.  Include after a <model>_casadi.h, whose casadi_real and casadi_int are
// macros; never in one translation unit with CasADi's C++ headers (backends_kernel.hpp).
#pragma once

#ifndef casadi_int
#error "include a <model>_casadi.h (CasADi's generated C) before backends_function.hpp"
#endif

#include "backends_kernel.hpp"
#include "servo.hpp"

#include <algorithm>
#include <cstring>
#include <initializer_list>
#include <memory>
#include <stdexcept>
#include <string>
#include <utility>
#include <vector>

// where the build expanded generated/<model>/casadi/<model>_functions.casadi.tar.gz
// (CMakeLists.txt: <build>/casadi, one directory per model)
#ifndef HAPGEN_CASADI_DIR
#define HAPGEN_CASADI_DIR "build/casadi"
#endif

namespace servo::detail {

struct hapgen_guard_codes {
    const char *name;       // <model>_<function>
    int n;                  // entries of the CasADi `guard` output
    int codes[16];          // status code of each, spec order
};
// The guard codes of <model>_<function> in this build (backends.cpp, from the table CMake
// writes from the specs); throws naming the function if it has none.
const hapgen_guard_codes &guard_codes(const std::string &name);

// The backend backend.<model> names (one of backend_names()); throws naming the key.
std::string chosen_backend(const Config &cfg, const std::string &model);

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
inline std::pair<long, long> dense_shape(const casadi_int *sp, const std::string &what)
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


inline constexpr int CASADI_EVAL_FAILED = 1000;   // the kernel itself returned non-zero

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
        if (dir_.empty()) dir_ = std::string(HAPGEN_CASADI_DIR) + "/" + model;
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


}  // namespace servo::detail
