// The "casadi" backend's kernel: a saved .casadi Function through CasADi's C++ API.
#include "backends_kernel.hpp"

#include <casadi/casadi.hpp>

#include <stdexcept>

namespace servo {

namespace {

class LoadedKernel final : public Kernel {
public:
    explicit LoadedKernel(const std::string &path)
    {
        try {
            f_ = casadi::Function::load(path);
        } catch (const std::exception &e) {
            throw std::runtime_error("cannot load the CasADi Function " + path + ": " + e.what());
        }
        name = f_.name();
        sz_arg = f_.sz_arg();
        sz_res = f_.sz_res();
        iw_.assign(f_.sz_iw(), 0);
        w_.assign(f_.sz_w(), 0.0);
        for (casadi_int i = 0; i < f_.n_in(); ++i) {
            if (!f_.sparsity_in(i).is_dense())
                throw std::runtime_error(path + ": input " + f_.name_in(i) + " is sparse");
            in_shape.emplace_back(f_.size1_in(i), f_.size2_in(i));
        }
        for (casadi_int i = 0; i < f_.n_out(); ++i) {
            if (!f_.sparsity_out(i).is_dense())
                throw std::runtime_error(path + ": output " + f_.name_out(i) + " is sparse");
            out_shape.emplace_back(f_.size1_out(i), f_.size2_out(i));
        }
        mem_ = static_cast<int>(f_.checkout());
    }
    ~LoadedKernel() override { f_.release(mem_); }
    int eval(const double **arg, double **res) override
    {
        return f_(arg, res, iw_.data(), w_.data(), mem_);
    }

private:
    casadi::Function f_;
    std::vector<casadi_int> iw_;
    std::vector<double> w_;
    int mem_ = 0;
};

}  // namespace

std::unique_ptr<Kernel> load_casadi_kernel(const std::string &path)
{
    return std::make_unique<LoadedKernel>(path);
}

}  // namespace servo
