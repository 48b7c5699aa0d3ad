    const gpcpid_real z1 = s->ref_z1;
    const gpcpid_real z2 = s->ref_z2;
    rc = z1;
    s->ref_z1 = ref_ad[0][0] * z1 + ref_ad[0][1] * z2 + ref_bd[0] * x1;
    s->ref_z2 = ref_ad[1][0] * z1 + ref_ad[1][1] * z2 + ref_bd[1] * x1;
