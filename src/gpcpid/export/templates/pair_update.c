/* One sample of a primary / secondary pair sharing ONE integral: the primary (pa, overflow
 * > 0) holds it; the part of its command its saturation cuts off, (w_a - u_a) * overflow, is
 * added to the secondary's command; the primary's anti-windup acts on what the secondary
 * cannot deliver, (u_b - w_b) / overflow. The secondary's integral state is left as it is.${ff_note} */
static void pair_update(const gpcpid_pid_params *pa, gpcpid_pid_state *sa,
                        const gpcpid_pid_params *pb, gpcpid_pid_state *sb, gpcpid_real r,
                        gpcpid_real y,${ff_parameters} gpcpid_real *ua_out, gpcpid_real *ub_out)
{
    gpcpid_real wa;
    gpcpid_real da;
    gpcpid_real xa;
    gpcpid_real e;
    gpcpid_real wb;
    gpcpid_real db;
    gpcpid_real xb;
    gpcpid_real eb;
    const gpcpid_real ua = pid_core(pa, sa, r, y, ${ffa}, &wa, &da, &xa, &e);
    const gpcpid_real ub = pid_core(pb, sb, r, y, (wa - ua) * pa->overflow${ffb}, &wb, &db, &xb,
                                    &eb);
    (void)eb;
    sa->integral = pid_integrate(pa, sa->integral, e, (ub - wb) / pa->overflow,
                                 wb > pb->u_max, wb < pb->u_min);
    sa->dfilt = da;
    sa->prev = xa;
    sa->u_prev = ua;
    sa->w_prev = wa;
    sb->dfilt = db;
    sb->prev = xb;
    sb->u_prev = ub;
    sb->w_prev = wb;
    *ua_out = ua;
    *ub_out = ub;
}
