// The dumbbell's functions for the hybrid module (runtime/hybrid: the table dbh_model that
// dbh_config.backend points to) on the backend the config key backend.dumbbell names:
//   "c"         our generated C (the module's own table, dbh_our_model());
//   "casadi_c"  CasADi's generated C (dumbbell_casadi.c, from the model's archive in generated/);
//   "casadi"    the saved .casadi Functions through CasADi's C++ API (backend.casadi_dir).
// The same contract as backends.hpp: row-major arrays, our status codes (the CasADi guard
// output mapped to them), nothing written on a non-zero status, every work array
// allocated at construction.  One instance per consumer; its table lives as long as it.
#pragma once

#include <memory>

extern "C" {
#include "dumbbell_hybrid.h"
}

namespace servo {

class Config;

class DumbbellModel {
public:
    virtual ~DumbbellModel() = default;
    virtual const char *backend() const = 0;
    // for dbh_config.backend: the functions the hybrid module calls
    virtual const dbh_model *table() const = 0;
};

// Throws std::runtime_error naming the key, the backend and what is missing (as
// make_puma_model).
std::unique_ptr<DumbbellModel> make_dumbbell_model(const Config &cfg);

}  // namespace servo
