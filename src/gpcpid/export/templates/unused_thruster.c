    (void)pt;
