    gpcpid_real ffm_w1; /* feedforward: the model reading's filter, first state */
    gpcpid_real ffm_w2; /* feedforward: the model reading's filter, second state */
