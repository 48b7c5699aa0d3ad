#define GPCPID_VERSION "${version}"
#define GPCPID_DESIGN_HASH "${hash}"
#define GPCPID_TS ${ts} /* sample time [s] */
#define GPCPID_MODE ${mode}
#define GPCPID_USES_FIN ${uses_fin}
#define GPCPID_USES_THRUSTER ${uses_thruster}
#define GPCPID_SCHEDULED 1
#define GPCPID_SCHED_X_NAME "${x_name}" /* first scheduling variable */
#define GPCPID_SCHED_Y_NAME "${y_name}" /* second scheduling variable */
#define GPCPID_SCHED_NX ${nx}
#define GPCPID_SCHED_NY ${ny}
${measurement_filter_macro}

/* The autopilot's state: both channels and the last valid scheduling variables. */
typedef struct {
    gpcpid_pid_state fin;
    gpcpid_pid_state thruster;
    gpcpid_real sched_x; /* last valid ${x_name} */
    gpcpid_real sched_y; /* last valid ${y_name} */
${measurement_filter_state}
} gpcpid_state;

/* Start (or restart) the autopilot: integral and derivative filter 0, previous
 * sample = this sensor reading y0 [deg] (no derivative kick); r0 the reference.
 * The scheduling variables start at the lower edge of the grid until a valid value
 * arrives. */
void gpcpid_init(gpcpid_state *s, gpcpid_real r0, gpcpid_real y0);

/* One sample, once per GPCPID_TS: reference r [deg], sensor reading y [deg] and the
 * scheduling variables ${vx} (${x_name}) and ${vy} (${y_name}) in (units of the
 * sweep's grid; clamped to the grid; a NaN holds the last valid value); both
 * actuator commands [deg] out (after saturation; an unused actuator gets 0). */
gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y, gpcpid_real ${vx},
                            gpcpid_real ${vy});

/* gpcpid_step with the set-point path's outputs of a flight (computed upstream, by the
 * flight computer's reference model and feedforward: gpcpid.flight.fly.flight_reference):
 * r_seen [deg] the reference the PIDs see, ff_fin and ff_thruster [deg] the feedforward
 * commands added to each channel's command before its limits (the secondary's after the
 * pair's overflow). gpcpid_step(s, r, y, ...) is gpcpid_step_ff(s, r, y, 0, 0, ...). */
gpcpid_commands gpcpid_step_ff(gpcpid_state *s, gpcpid_real r_seen, gpcpid_real y,
                               gpcpid_real ff_fin, gpcpid_real ff_thruster, gpcpid_real ${vx},
                               gpcpid_real ${vy});

/* The parameters the schedule gives at (sx, sy) (clamped; no NaN handling): for
 * telemetry and tests; an unused channel gets all-zero parameters. */
void gpcpid_schedule_params(gpcpid_real sx, gpcpid_real sy, gpcpid_pid_params *fin,
                            gpcpid_pid_params *thruster);
