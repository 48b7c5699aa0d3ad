static void channel_init(gpcpid_pid_state *c, int derivative_on_error, gpcpid_real r0,
                         gpcpid_real y0)
{
    c->integral = (gpcpid_real)0;
    c->dfilt = (gpcpid_real)0;
    c->prev = derivative_on_error ? r0 - y0 : y0;
    c->u_prev = (gpcpid_real)0;
    c->w_prev = (gpcpid_real)0;
}
