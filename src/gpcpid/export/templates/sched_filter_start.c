    s->mf_w1 = (gpcpid_real)0;
    s->mf_w2 = (gpcpid_real)0;
    s->mf_y0 = y0;
    s->mf_started = 0; /* started at the first sample, with its coefficients */
