    const gpcpid_real rc = reference_model(s, r); /* what the PIDs see */
