/* Back-calculation tracking time from the (interpolated) gains, as
 * gpcpid.control.pid.DiscretePid.effective_tracking_time: sqrt(Ti Td) with a derivative, Ti / 2
 * without, at least Ts; max(Ts, 1) without an integral or a proportional part. */
static gpcpid_real tracking_time(gpcpid_real kp, gpcpid_real ki, gpcpid_real kd,
                                 gpcpid_real ts)
{
    gpcpid_real ti;
    gpcpid_real td;
    gpcpid_real tt;
    if (!(ki < 0 || ki > 0) || !(kp < 0 || kp > 0)) { /* ki == 0 or kp == 0 */
        return ts < 1 ? (gpcpid_real)1 : ts;
    }
    ti = GPCPID_FABS(kp / ki);
    td = GPCPID_FABS(kd / kp);
    tt = td > 0 ? GPCPID_SQRT(ti * td) : (gpcpid_real)0.5 * ti;
    return tt > ts ? tt : ts;
}
