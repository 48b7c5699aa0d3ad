#define GPCPID_MEASUREMENT_FILTER 1 /* the PIDs act on the filtered measurement */
#define GPCPID_FILTER_SCHEDULED 1 /* its Tf is interpolated on the grid */
