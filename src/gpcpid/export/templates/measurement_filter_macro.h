#define GPCPID_MEASUREMENT_FILTER 1 /* the PIDs act on the filtered measurement */
