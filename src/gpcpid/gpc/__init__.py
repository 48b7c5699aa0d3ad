"""The GPC-based PID design, one concept per module (imports point down this list):

* :mod:`~gpcpid.gpc.autopilot` -- :func:`design_autopilot`, the dual-actuator design;
* :mod:`~gpcpid.gpc.channel` -- one channel: reduction, ZOH model, :func:`design_siso`;
* :mod:`~gpcpid.gpc.weights` -- the cost weights: manual ``Q``, the automatic search;
* :mod:`~gpcpid.gpc.integral` -- a pair's shared integral (pair mode);
* :mod:`~gpcpid.gpc.spec` -- the options and their validation (:class:`AutopilotOptions`);
* :mod:`~gpcpid.gpc.search` -- the deterministic search ``maximize``;
* :mod:`~gpcpid.gpc.law` -- the GPC law and its PID form (paper eq. 16-24).
"""
