    gpcpid_real ffm_x[GPCPID_FF_N]; /* feedforward: the nominal plant model's state */
