    gpcpid_real mf_w1; /* measurement filter: first state */
    gpcpid_real mf_w2; /* measurement filter: second state */
