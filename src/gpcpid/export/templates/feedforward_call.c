    gpcpid_real ff_fin;
    gpcpid_real ff_thruster;
    const gpcpid_real rc = feedforward(s, r, &ff_fin, &ff_thruster); /* r_seen and u_ff */
