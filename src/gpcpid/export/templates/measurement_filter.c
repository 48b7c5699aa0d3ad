/* ---- the measurement filter (gpcpid.control.measurement_filter): F(s) = 1/(1 + s Tf + (s Tf)^2/2),
 * Tf = ${filter_tf} s, Tustin at GPCPID_TS, transposed direct form II; the PIDs act on its
 * output in all their terms (the reference is not filtered) ---- */
static const gpcpid_real mf_b0 = ${b0};
static const gpcpid_real mf_b1 = ${b1};
static const gpcpid_real mf_b2 = ${b2};
static const gpcpid_real mf_a1 = ${a1};
static const gpcpid_real mf_a2 = ${a2};

/* Start at rest at the sensor reading y0 (its output is then y0: no start transient). */
static void measurement_filter_start(gpcpid_state *s, gpcpid_real y0)
{
    s->mf_w1 = (((mf_b1 - mf_a1) + mf_b2) - mf_a2) * y0;
    s->mf_w2 = (mf_b2 - mf_a2) * y0;
}

/* One sample: the filtered measurement (mfilter_update, operation for operation). */
static gpcpid_real measurement_filter(gpcpid_state *s, gpcpid_real y)
{
    const gpcpid_real yf = mf_b0 * y + s->mf_w1;
    gpcpid_real w1 = mf_b1 * y - mf_a1 * yf + s->mf_w2;
    gpcpid_real w2 = mf_b2 * y - mf_a2 * yf;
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
