#define GPCPID_VERSION "${version}"
#define GPCPID_DESIGN_HASH "${hash}"
#define GPCPID_TS ${ts} /* sample time [s] */
#define GPCPID_MODE ${mode}
#define GPCPID_USES_FIN ${uses_fin}
#define GPCPID_USES_THRUSTER ${uses_thruster}
#define GPCPID_SCHEDULED 0
#define GPCPID_REFERENCE_MODEL ${reference_model}
${measurement_filter_macro}
${feedforward_macro}

/* The autopilot's state (both channels; an unused one stays as initialised). */
typedef struct {
    gpcpid_pid_state fin;
    gpcpid_pid_state thruster;
${reference_model_state}
${measurement_filter_state}
${feedforward_state}
} gpcpid_state;

${parameter_declarations}

/* Start (or restart) the autopilot: integral and derivative filter 0, previous
 * sample = this sensor reading y0 [deg] (no derivative kick); r0 the reference${r0_note}
void gpcpid_init(gpcpid_state *s, gpcpid_real r0, gpcpid_real y0);

/* One sample, once per GPCPID_TS: reference r [deg] and sensor reading y [deg] in,
 * both actuator commands [deg] out (after saturation; an unused actuator gets 0). */
gpcpid_commands gpcpid_step(gpcpid_state *s, gpcpid_real r, gpcpid_real y);
