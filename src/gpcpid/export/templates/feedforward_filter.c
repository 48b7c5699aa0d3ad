/* the measurement filter F on the model's reading: the same step as measurement_filter (same
 * coefficients, same operations), on its own state */
static gpcpid_real model_filter(gpcpid_state *s, gpcpid_real y)
{
    const gpcpid_real yf = mf_b0 * y + s->ffm_w1;
    gpcpid_real w1 = mf_b1 * y - mf_a1 * yf + s->ffm_w2;
    gpcpid_real w2 = mf_b2 * y - mf_a2 * yf;
    if (GPCPID_FABS(w1) < GPCPID_TINY) {
        w1 = (gpcpid_real)0;
    }
    if (GPCPID_FABS(w2) < GPCPID_TINY) {
        w2 = (gpcpid_real)0;
    }
    s->ffm_w1 = w1;
    s->ffm_w2 = w2;
    return yf;
}
