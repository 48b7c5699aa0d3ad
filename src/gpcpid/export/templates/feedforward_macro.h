#define GPCPID_FEEDFORWARD 1 /* model-following feedforward (gpcpid.control.feedforward) */
#define GPCPID_FF_N ${n} /* states of its nominal plant model */
