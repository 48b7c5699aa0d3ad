    rc = x1;
