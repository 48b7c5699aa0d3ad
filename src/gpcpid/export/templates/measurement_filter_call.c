    const gpcpid_real yf = measurement_filter(s, y); /* what the PIDs act on */
