    const gpcpid_real yf = measurement_filter(s, y, s->sched_x, s->sched_y); /* what the PIDs act on */
