#include <math.h>

#include "gpcpid_autopilot.h"

/* a parameter literal (the exact double value) as gpcpid_real */
#define GPCPID_C(x) ((gpcpid_real)(x))

#ifdef GPCPID_SINGLE
#define GPCPID_FABS(x) fabsf(x)
#define GPCPID_SQRT(x) sqrtf(x)
#define GPCPID_TINY 1e-30f     /* flush-to-zero threshold of the derivative filter */
#define GPCPID_NO_RATE 1e30f   /* rate limits at or above this mean none */
#else
#define GPCPID_FABS(x) fabs(x)
#define GPCPID_SQRT(x) sqrt(x)
#define GPCPID_TINY 1e-290
#define GPCPID_NO_RATE 1e300
#endif
