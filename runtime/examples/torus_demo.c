/* Nearest point of the torus to R, and the null-space filter there. */
#include <stdio.h>
#include "torus.h"

int main(void) {
    torus_params p = TORUS_PARAMS_DEFAULT;             /* L1 = 0.20 m, L2 = 0.08 m, C = 0 */
    const double x_r[3] = {0.10, 0.03, 0.25};           /* robot end point, m */
    double theta[2], S[36];
    int status = torus_closest_point(&p, x_r, theta);
    if (status != TORUS_OK) { fprintf(stderr, "%s\n", torus_status_message(status)); return 1; }
    torus_null_space_filter(&p, theta, S);
    printf("theta = %.6f %.6f rad, S_33 = %.3f\n", theta[0], theta[1], S[14]);
    return 0;
}
