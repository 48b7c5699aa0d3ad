/* gpcpid_selftest.c: self test of the generated autopilot (design hash
 * ${hash}).
 * The expected commands were computed by the generator with the project's own
 * controller step (gpcpid.control.pid, strict IEEE double) on the inputs below. */
#include <math.h>

#include "gpcpid_autopilot.h"

#define GPCPID_SELFTEST_N ${samples}

${tables}

double gpcpid_selftest(void)
{
    gpcpid_state s;
    gpcpid_commands u;
    double worst = 0.0;
    double range = 0.0;
    double d;
    int k;
    for (k = 0; k < GPCPID_SELFTEST_N; ++k) {
        range = fabs(st_fin[k]) > range ? fabs(st_fin[k]) : range;
        range = fabs(st_thruster[k]) > range ? fabs(st_thruster[k]) : range;
    }
    gpcpid_init(&s, (gpcpid_real)st_r[0], (gpcpid_real)st_y[0]);
    for (k = 0; k < GPCPID_SELFTEST_N; ++k) {
        u = ${step_call};
        d = fabs((double)u.fin - st_fin[k]);
        worst = (d > worst || d != d) ? d : worst;
        d = fabs((double)u.thruster - st_thruster[k]);
        worst = (d > worst || d != d) ? d : worst;
    }
    return range > 0.0 ? worst / range : worst;
}
