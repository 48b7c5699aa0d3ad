/* ---- the scheduled measurement filter (gpcpid.control.measurement_filter):
 * F(s) = 1/(1 + s Tf + (s Tf)^2/2) with Tf interpolated on the grid like the gains (table
 * gpcpid_sched_filter_tf), Tustin at GPCPID_TS recomputed from that Tf at every sample
 * (measurement_filter_coefficients, operation for operation; Tf = 0: no filter, b0 = 1 and
 * the rest 0), transposed direct form II whose states w1, w2 carry over when the
 * coefficients change; the PIDs act on its output in all their terms (the reference is not
 * filtered) ---- */
static gpcpid_real sched_filter_tf(gpcpid_real sx, gpcpid_real sy)
{
    gpcpid_real tx;
    gpcpid_real ty;
    int i;
    int i1;
    int j;
    int j1;
${cells}
    return sched_lerp(gpcpid_sched_filter_tf, i, i1, j, j1, tx, ty);
}

/* c = (b0, b1, b2, a1, a2) of the filter of time constant tf [s] at GPCPID_TS. */
static void sched_filter_coefficients(gpcpid_real tf, gpcpid_real c[5])
{
    gpcpid_real k;
    gpcpid_real a0;
    if (tf <= (gpcpid_real)0) {
        c[0] = (gpcpid_real)1;
        c[1] = (gpcpid_real)0;
        c[2] = (gpcpid_real)0;
        c[3] = (gpcpid_real)0;
        c[4] = (gpcpid_real)0;
        return;
    }
    k = (gpcpid_real)2 * tf / ${ts};
    a0 = (gpcpid_real)1 + k + (gpcpid_real)0.5 * k * k;
    c[0] = (gpcpid_real)1 / a0;
    c[1] = (gpcpid_real)2 / a0;
    c[2] = (gpcpid_real)1 / a0;
    c[3] = ((gpcpid_real)2 - k * k) / a0;
    c[4] = ((gpcpid_real)1 - k + (gpcpid_real)0.5 * k * k) / a0;
}

/* One sample at the scheduling variables (sx, sy): the filtered measurement (mfilter_update,
 * operation for operation). The first sample starts the filter at rest at the reading y0 of
 * gpcpid_init with this sample's coefficients (mfilter_rest). */
static gpcpid_real measurement_filter(gpcpid_state *s, gpcpid_real y, gpcpid_real sx,
                                      gpcpid_real sy)
{
    gpcpid_real c[5];
    gpcpid_real yf;
    gpcpid_real w1;
    gpcpid_real w2;
    sched_filter_coefficients(sched_filter_tf(sx, sy), c);
    if (!s->mf_started) {
        s->mf_w1 = (((c[1] - c[3]) + c[2]) - c[4]) * s->mf_y0;
        s->mf_w2 = (c[2] - c[4]) * s->mf_y0;
        s->mf_started = 1;
    }
    yf = c[0] * y + s->mf_w1;
    w1 = c[1] * y - c[3] * yf + s->mf_w2;
    w2 = c[2] * y - c[4] * yf;
    if (GPCPID_FABS(w1) < GPCPID_TINY) {
        w1 = (gpcpid_real)0; /* flush before it turns subnormal (as the simulator does) */
    }
    if (GPCPID_FABS(w2) < GPCPID_TINY) {
        w2 = (gpcpid_real)0;
    }
    s->mf_w1 = w1;
    s->mf_w2 = w2;
    return yf;
}
