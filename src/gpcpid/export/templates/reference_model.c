/* ---- the reference model (gpcpid.control.reference_model): time-optimal trajectory (Han's fhan) ----
 * the controllers see its output r_c, not the raw reference ---- */
static const gpcpid_real ref_accel = ${accel}; /* [deg/s^2] */
static const gpcpid_real ref_ts = ${ts};
${smoothing_filter}

/* One sample: returns the reference the controllers see now, advances the model
 * towards the raw reference r. */
static gpcpid_real reference_model(gpcpid_state *s, gpcpid_real r)
{
    const gpcpid_real x1 = s->ref_x1;
    const gpcpid_real x2 = s->ref_x2;
    gpcpid_real rc;
    gpcpid_real d;
    gpcpid_real d0;
    gpcpid_real y;
    gpcpid_real a0;
    gpcpid_real sy;
    gpcpid_real a;
    gpcpid_real sa;
    gpcpid_real u;
${output}
    d = ref_accel * ref_ts;
    d0 = ref_ts * d;
    y = (x1 - r) + ref_ts * x2;
    a0 = GPCPID_SQRT(d * d + GPCPID_C(8.0) * ref_accel * GPCPID_FABS(y));
    sy = y > 0 ? (gpcpid_real)1 : (gpcpid_real)-1;
    a = GPCPID_FABS(y) > d0 ? x2 + GPCPID_C(0.5) * (a0 - d) * sy : x2 + y / ref_ts;
    sa = a > 0 ? (gpcpid_real)1 : (gpcpid_real)-1;
    u = GPCPID_FABS(a) > d ? -ref_accel * sa : -ref_accel * a / d;
    s->ref_x1 = x1 + ref_ts * x2;
    s->ref_x2 = x2 + ref_ts * u;
    return rc;
}
