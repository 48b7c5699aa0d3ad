    gpcpid_real mf_w1; /* measurement filter: first state */
    gpcpid_real mf_w2; /* measurement filter: second state */
    gpcpid_real mf_y0; /* the reading of gpcpid_init (the filter starts at rest there) */
    int mf_started; /* 0 until the first sample has started the filter */
