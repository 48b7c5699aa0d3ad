    s->ffm_w1 = (((mf_b1 - mf_a1) + mf_b2) - mf_a2) * y0; /* F at rest at y0 */
    s->ffm_w2 = (mf_b2 - mf_a2) * y0;
