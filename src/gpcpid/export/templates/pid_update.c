/* One sample of one channel with its own integral${ff_note}. */
static gpcpid_real pid_update(const gpcpid_pid_params *p, gpcpid_pid_state *s, gpcpid_real r,
                              gpcpid_real y${ff_parameter})
{
    gpcpid_real w;
    gpcpid_real d;
    gpcpid_real x;
    gpcpid_real e;
    const gpcpid_real u = pid_core(p, s, r, y, ${ff}, &w, &d, &x, &e);
    s->integral = pid_integrate(p, s->integral, e, u - w, w > p->u_max, w < p->u_min);
    s->dfilt = d;
    s->prev = x;
    s->u_prev = u;
    s->w_prev = w;
    return u;
}
