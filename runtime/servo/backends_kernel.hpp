// Internal to the model-call seam (backends.cpp): one CasADi Function evaluated on raw
// pointers.  Apart from backends.cpp so that CasADi's C++ headers (backends_casadi.cpp)
// and the headers of CasADi's generated C, which define casadi_int as a macro, are never
// in one translation unit.
#pragma once

#include <memory>
#include <string>
#include <utility>
#include <vector>

namespace servo {

// The evaluation of one CasADi Function on raw pointers (CasADi's convention: dense
// column-major matrices, inputs then the parameter vector p, last output `guard`), with
// its work arrays.
class Kernel {
public:
    virtual ~Kernel() = default;
    virtual int eval(const double **arg, double **res) = 0;
    size_t sz_arg = 0, sz_res = 0;
    std::vector<std::pair<long, long>> in_shape, out_shape;   // rows, columns (dense)
    std::string name;
};


// casadi::Function::load(path) with its work arrays and checked-out memory
// (backends_casadi.cpp; only in a build with CasADi's C++ library).
std::unique_ptr<Kernel> load_casadi_kernel(const std::string &path);

}  // namespace servo
