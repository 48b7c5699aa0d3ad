/* gpcpid_autopilot.h: roll autopilot (fin + thruster), generated C99. */
${comment}
#ifndef GPCPID_AUTOPILOT_H
#define GPCPID_AUTOPILOT_H

#ifdef GPCPID_SINGLE
typedef float gpcpid_real;   /* -DGPCPID_SINGLE: single precision (see docs/flight-code.md) */
#else
typedef double gpcpid_real;  /* default: double precision, as the simulator */
#endif

#define GPCPID_AW_NONE 0
#define GPCPID_AW_BACK_CALCULATION 1
#define GPCPID_AW_CONDITIONAL 2

#define GPCPID_MODE_INDEPENDENT 0           /* each actuator its own PID and integral */
#define GPCPID_MODE_PAIR_FIN_PRIMARY 1      /* one shared integral, held by the fin */
#define GPCPID_MODE_PAIR_THRUSTER_PRIMARY 2 /* one shared integral, held by the thruster */

/* One channel's parameters (gpcpid.control.pid.DiscretePid.params()); angles in deg, time in s. */
typedef struct {
    gpcpid_real kp;       /* proportional gain [deg/deg] */
    gpcpid_real ki;       /* integral gain [1/s] */
    gpcpid_real kd;       /* derivative gain [s] */
    gpcpid_real tf;       /* derivative filter time constant [s] */
    gpcpid_real ts;       /* sample time [s] */
    gpcpid_real b;        /* set-point weight of the proportional term */
    gpcpid_real u_min;    /* command saturation [deg] */
    gpcpid_real u_max;
    gpcpid_real tt;       /* back-calculation tracking time [s] */
    gpcpid_real rate;     /* command rate limit [deg/s] (INFINITY: none) */
    gpcpid_real post;     /* post-filter coefficient u = v - post u_prev (0: none) */
    gpcpid_real overflow; /* pair mode: saturation excess -> other actuator (0: off) */
    int anti_windup;      /* GPCPID_AW_* */
    int derivative_on_error; /* 1: derivative of the error, 0: of the measurement */
} gpcpid_pid_params;

/* One channel's state (gpcpid.control.pid state layout). */
typedef struct {
    gpcpid_real integral; /* integral term, in command units [deg] */
    gpcpid_real dfilt;    /* derivative filter output [deg] */
    gpcpid_real prev;     /* previous measurement (or error) [deg] */
    gpcpid_real u_prev;   /* previous command after rate limit and saturation [deg] */
    gpcpid_real w_prev;   /* previous unlimited command [deg] */
} gpcpid_pid_state;

/* Both actuator commands of one sample [deg]: fin deflection, thruster command. */
typedef struct {
    gpcpid_real fin;
    gpcpid_real thruster;
} gpcpid_commands;

${interface}


/* Self test (gpcpid_selftest.c, optional): runs the autopilot on the built-in input sequence
 * and returns the largest deviation from the commands the generator computed with the
 * project's reference, relative to their range (0 in double precision built with
 * -ffp-contract=off; ~1e-16 with fused multiply-add; 1e-7 to 1e-4 in single precision). */
double gpcpid_selftest(void);

#endif /* GPCPID_AUTOPILOT_H */
