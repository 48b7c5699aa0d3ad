    (void)r0;
    s->ref_x1 = y0;
    s->ref_x2 = (gpcpid_real)0;
    s->ref_z1 = y0;
    s->ref_z2 = (gpcpid_real)0;
