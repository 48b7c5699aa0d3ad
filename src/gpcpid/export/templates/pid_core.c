/* ---- the controller equations: gpcpid.control.pid.pid_core, pid_integrate, pid_update and
 * pair_update, operation for operation and in the same order ---- */

/* Output part of one channel (no integrator update). ff is added to the command before the
 * post filter (the pair's overflow; 0 otherwise). Returns the command after rate limit and
 * saturation; *w_out the unlimited command, *d_out the new derivative-filter state, *x_out
 * the sample the derivative acts on, *e_out the error r - y. */
static gpcpid_real pid_core(const gpcpid_pid_params *p, const gpcpid_pid_state *s,
                            gpcpid_real r, gpcpid_real y, gpcpid_real ff,
                            gpcpid_real *w_out, gpcpid_real *d_out, gpcpid_real *x_out,
                            gpcpid_real *e_out)
{
    const gpcpid_real e = r - y;
    gpcpid_real x;
    gpcpid_real dsign;
    gpcpid_real d;
    gpcpid_real v;
    gpcpid_real w;
    gpcpid_real u;
    if (p->derivative_on_error) {
        x = e;
        dsign = (gpcpid_real)1;
    } else {
        x = y;
        dsign = (gpcpid_real)-1;
    }
    /* derivative: backward Euler of kd s / (tf s + 1) */
    d = (p->tf * s->dfilt + dsign * p->kd * (x - s->prev)) / (p->tf + p->ts);
    if (GPCPID_FABS(d) < GPCPID_TINY) {
        d = (gpcpid_real)0; /* flush before it turns subnormal (as the simulator does) */
    }
    v = p->kp * (p->b * r - y) + s->integral + d + ff;
    w = v - p->post * s->w_prev; /* optional post filter u = v - post u_prev */
    u = w;
    if (p->rate < GPCPID_NO_RATE) {
        const gpcpid_real du_max = p->rate * p->ts;
        const gpcpid_real hi = s->u_prev + du_max;
        const gpcpid_real lo = s->u_prev - du_max;
        u = u > hi ? hi : u;
        u = u < lo ? lo : u;
    }
    u = u > p->u_max ? p->u_max : u;
    u = u < p->u_min ? p->u_min : u;
    *w_out = w;
    *d_out = d;
    *x_out = x;
    *e_out = e;
    return u;
}

/* Integrator update with anti-windup: du is the unmet command (u - w), sat_hi / sat_lo
 * whether the unlimited command lies above / below the limits. */
static gpcpid_real pid_integrate(const gpcpid_pid_params *p, gpcpid_real s0, gpcpid_real e,
                                 gpcpid_real du, int sat_hi, int sat_lo)
{
    gpcpid_real inc = p->ki * p->ts * e;
    if (p->anti_windup == GPCPID_AW_BACK_CALCULATION) {
        inc += (p->ts / p->tt) * du;
    } else if (p->anti_windup == GPCPID_AW_CONDITIONAL) {
        if ((sat_hi && inc > 0) || (sat_lo && inc < 0)) {
            inc = (gpcpid_real)0;
        }
    }
    return s0 + inc;
}
