    feedforward_start(s, y0);
