    measurement_filter_start(s, y0);
