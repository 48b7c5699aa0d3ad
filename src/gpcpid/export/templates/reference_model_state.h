    gpcpid_real ref_x1; /* reference model: trajectory [deg] */
    gpcpid_real ref_x2; /* reference model: its rate [deg/s] */
    gpcpid_real ref_z1; /* smoothing filter output [deg] */
    gpcpid_real ref_z2; /* smoothing filter rate [deg/s] */
