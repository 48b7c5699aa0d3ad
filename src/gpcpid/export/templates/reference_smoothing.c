/* smoothing filter omega^2/(s + omega)^2, omega = ${omega} rad/s, exact ZOH */
static const gpcpid_real ref_ad[2][2] = {
    {${ad00}, ${ad01}},
    {${ad10}, ${ad11}}
};
static const gpcpid_real ref_bd[2] = {
    ${bd0}, ${bd1}
};
