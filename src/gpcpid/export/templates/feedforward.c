/* ---- the model-following feedforward (gpcpid.control.feedforward) ----
 * per sample: the reference model's velocity x2(k) and acceleration (x2(k+1) - x2(k)) / Ts
 * ask for the roll moment m = acc + damping vel; each actuator gets u_ff = m share; the
 * nominal plant model (actuators, their delays, the sensor: exact ZOH at GPCPID_TS) driven by
 * u_ff gives the reading the trajectory should produce, y_m = C x; the PIDs see
 * r_seen = ${r_seen_text} and add u_ff to their commands before the limits ---- */
static const gpcpid_real ff_damping = ${damping}; /* the rigid body's A2 [1/s] */
static const gpcpid_real ff_share_fin = ${share_fin}; /* [deg per deg/s^2] */
static const gpcpid_real ff_share_thruster = ${share_thruster}; /* [command per deg/s^2] */

/* the nominal plant model x(k+1) = ffm_a x(k) + ffm_b [u_ff_fin, u_ff_thruster], y_m = ffm_c x
 * (states: ${states}) */
${model_a}
${model_b}
${model_c}
/* its state at rest per unit of sensor reading (roll = y0 / k_sensor, reading = y0) */
${model_rest}
${model_filter}

/* Start the model at rest at the sensor reading y0 (after the reference model's start). */
static void feedforward_start(gpcpid_state *s, gpcpid_real y0)
{
    int i;
    for (i = 0; i < GPCPID_FF_N; i++) {
        s->ffm_x[i] = ffm_rest[i] * y0;
    }
${model_filter_start}
}

/* One sample: advances the reference model towards the raw reference r and the plant model,
 * writes the feedforward commands, returns the reference the PIDs see (r_seen). */
static gpcpid_real feedforward(gpcpid_state *s, gpcpid_real r, gpcpid_real *ff_fin,
                               gpcpid_real *ff_thruster)
{
    const gpcpid_real vel = s->ref_x2; /* the trajectory's velocity x2(k) [deg/s] */
    gpcpid_real acc;
    gpcpid_real m;
    gpcpid_real ym;
    gpcpid_real xn[GPCPID_FF_N];
    int i;
    int j;
    (void)reference_model(s, r); /* now s->ref_x2 = x2(k+1) */
    acc = (s->ref_x2 - vel) / ref_ts;
    m = acc + ff_damping * vel;
    *ff_fin = m * ff_share_fin;
    *ff_thruster = m * ff_share_thruster;
    ym = (gpcpid_real)0;
    for (i = 0; i < GPCPID_FF_N; i++) {
        ym += ffm_c[i] * s->ffm_x[i];
    }
    for (i = 0; i < GPCPID_FF_N; i++) {
        gpcpid_real v = (gpcpid_real)0;
        for (j = 0; j < GPCPID_FF_N; j++) {
            v += ffm_a[i][j] * s->ffm_x[j];
        }
        v += ffm_b[i][0] * *ff_fin;
        v += ffm_b[i][1] * *ff_thruster;
        xn[i] = v;
    }
    for (i = 0; i < GPCPID_FF_N; i++) {
        s->ffm_x[i] = xn[i];
    }
    return ${r_seen};
}
