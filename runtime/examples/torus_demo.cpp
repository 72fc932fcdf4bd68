// The same functions from C++: the header is extern "C" and the functions are
// pure, so they can be called from any thread with stack-allocated arrays.
#include <array>
#include <cstdio>

#include "torus.h"

int main() {
    torus_params p = TORUS_PARAMS_DEFAULT;
    const std::array<double, 3> x_r{0.10, 0.03, 0.25};
    std::array<double, 2> theta{};
    std::array<double, 2 * 3> J_vr{};
    if (torus_closest_point(&p, x_r.data(), theta.data()) != TORUS_OK) return 1;
    if (torus_closest_point_jacobian(&p, x_r.data(), J_vr.data()) != TORUS_OK) return 1;
    std::printf("theta = %.6f %.6f rad, dtheta1/dx = %.6f rad/m\n", theta[0], theta[1], J_vr[0]);
    const double on_axis[3] = {0.0, 0.5, 0.0};
    const int status = torus_closest_point(&p, on_axis, theta.data());
    std::printf("on the axis: status %d (%s)\n", status, torus_status_message(status));
    return status == TORUS_ON_TORUS_AXIS ? 0 : 1;
}
