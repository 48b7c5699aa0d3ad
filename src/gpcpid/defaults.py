"""Every default of the package, defined once.

Library signatures, the option objects (``DesignSpec``, ``CampaignSpec``, ``SweepConfig``,
``ReproduceOptions``, ``CompareOptions``, the page's ``DEFAULTS``) and the command line's help
texts read these names; none restates a value. Units are those of the parameter they default.
"""

from __future__ import annotations

# --- the GPC-PID design (gpcpid.gpc) -------------------------------------------------------
DEFAULT_MS = 1.6
"""Maximum-sensitivity target of the automatic weights (and of ``tune``, MIGO)."""
DEFAULT_HORIZONS: tuple[tuple[int, int], ...] = ((30, 6), (80, 4))
"""(prediction p, control m) horizons the automatic weight search tries, in samples."""
PAPER_HORIZONS: tuple[int, int] = (30, 6)
"""The paper's horizons, used with manual weights."""
DEFAULT_TS = 0.01
"""Control sample time [s] (paper: 100 Hz)."""
DEFAULT_KAPPA = 1e-5
"""Manual weights: scale of the normalised Q."""
DEFAULT_Q_INTEGRAL = 1e-5
"""Manual weights: integral weight of Q."""
DEFAULT_R: dict[str, dict[str, float]] = {
    "high": {"fin": 125.0, "thruster": 250.0},
    "middle": {"fin": 125.0, "thruster": 250.0},
    "low": {"fin": 1000.0, "thruster": 10000.0},
    "custom": {"fin": 125.0, "thruster": 250.0},
}
"""Manual move weights R per condition (paper Tables 3-4; middle altitude shares A2 with high)."""
DEFAULT_SISO_R = 100.0
"""Manual weights of a channel designed alone (``design_siso``, ``tune``): move weight R."""
DEFAULT_TAU_F = 0.01
"""Time constant [s] of the PID's derivative filter."""
DEFAULT_REFERENCE_AUTHORITY = 0.5
"""Fraction of the actuators' authority the reference model uses with automatic weights."""
DEFAULT_NOISE_AUTHORITY = 0.25
"""Fraction of each actuator's limit its closed-loop noise RMS may reach (``noise_var > 0``) in
the full-order GPC's and the incremental PID's searches."""
DEFAULT_SENSOR_NOISE = 0.09
"""Variance [deg^2 per sample] of the roll sensor's white noise the vehicle's design must
tolerate (the paper's: 0.3 deg rms at 100 Hz); ``tune``'s default is 0 (no noise unless given)."""
DEFAULT_NOISE_CAP = 0.1
"""The specification's cap on each command's closed-loop noise RMS as a fraction of that
actuator's limit (``--noise-cap``; docs/tuning.md: measured trade-off)."""
DEFAULT_MARGINS = "mil"
"""Flight-control margins the vehicle's design must meet (``--margins``): MIL-F-9490D's."""
MIL_GAIN_MARGIN_DB = 6.0
"""MIL-F-9490D: gain margin [dB] up and down at every loop break point."""
MIL_PHASE_MARGIN_DEG = 45.0
"""MIL-F-9490D: phase margin [deg] at every loop break point."""
DEFAULT_OVERSHOOT = 0.05
"""The specification's cap on the linear loop's overshoot of a unit set-point step (a fraction;
``--overshoot``)."""
DEFAULT_SETTLE_FACTOR = 2.0
"""A flight phase's roll command settles (2 % band) within this multiple of the time-optimal
bound of the frozen plant at the command (``gpcpid fly``'s tracking specification; issue 19's
criterion for the three conditions)."""
DEFAULT_SETTLING_BAND = 0.02
"""The settling band as a fraction of the step (the simulator's metrics use the same 2 %)."""
DEFAULT_FLY_NODES = 8
"""``gpcpid fly`` without a schedule: the default design at this many points along the
trajectory (the reference answer; spaced evenly in log qbar)."""
AMIGO_FILTER_N = 10.0
"""AMIGO's measurement filter rule in ``tune``: ``Tf = Ti/N`` (PI) or ``Td/N`` (PID) with the
second-order filter (Åström & Hägglund 2006, N = 2..20; docs/tuning.md says why 10)."""
DEFAULT_U_LIMIT = 1.0
"""``tune``'s command range (``--u-limit``): the noise cap's scale (1: the command normalised)."""
DEFAULT_FILTER_TF = "auto"
"""The measurement filter's time constant with automatic weights: designed (``"auto"``); with
manual weights none (0, the paper's loop)."""
FILTER_TF_BOX = (-3.0, 0.5)
"""The designed measurement filter's ``log10 Tf`` range [log10 s] (1 ms to 3.2 s)."""

# --- controllers beyond the PID (gpcpid.controllers) -----------------------------------------
DEFAULT_FULL_HORIZONS: tuple[int, int] = (100, 5)
"""(p, m) of the full-order GPC and the MPC, in samples."""

# --- campaigns (gpcpid.campaign) ---------------------------------------------------------------
# Both are "runs per simulate batch", and a run's row is the same bit for bit whatever the
# chunking (each run draws from its own stream; tests/test_campaign.py, test_campaign_dask.py),
# so neither changes a number. They stay two values because the directory's also fixes what is
# stored: the part files' names and run ranges (``part-S-E.parquet``), the work a killed
# campaign loses (at most the chunks in flight) and the CLI contract ``--chunk-size 1000``;
# the in-process one only bounds memory (the kernel's arrays of one batch).
DEFAULT_CHUNK = 2048
"""Runs per kernel call of an in-process :func:`gpcpid.campaign.run.run_campaign`."""
DEFAULT_CHUNK_SIZE = 1000
"""Runs per stored, resumable chunk of a campaign directory (``--chunk-size``)."""

# --- the scenario every command runs (gpcpid.sim, scenarios, campaign, compare, sweeps) ---------
DEFAULT_DURATION = 200.0
"""Length of a run [s] (the paper's figures)."""
DEFAULT_STEP = 20.0
"""The roll set-point step [deg] (the paper's 20 deg)."""
DEFAULT_REFERENCE = f"step:{DEFAULT_STEP:g}"
"""The reference of a run, as ``gpcpid simulate --reference`` reads it."""
DEFAULT_KERNEL = "auto"
"""The simulator's kernel (``simulate(kernel=...)``): the lane kernel without traces."""
DEFAULT_UNCERTAINTY = 0.3
"""Relative dispersion of A1 and A2 (the paper's +-30 %)."""
DEFAULT_COMPARE_RUNS = 1000
"""Monte Carlo runs of ``gpcpid compare``."""

# --- loop analysis (gpcpid analyze, gpcpid.analyze) --------------------------------------------
DEFAULT_ANALYZE_POINTS = 2000
"""Frequencies of the loop analysis' grid (log-spaced up to the Nyquist frequency ``pi/Ts``)."""
DEFAULT_ANALYZE_W_MIN = 1e-2
"""Lowest frequency [rad/s] of the loop analysis' grid."""
DEFAULT_ANALYZE_STEP_DURATION = 10.0
"""Length [s] of the linear loop's unit set-point step response (``gpcpid analyze``)."""

# --- gpcpid serve (gpcpid.web) ---------------------------------------------------------------
DEFAULT_SERVE_TIMEOUT = 60.0
"""Time limit [s] of one request of the page's API (``gpcpid serve --timeout``)."""
DEFAULT_SERVE_GRACE = 2.0
"""Seconds a stopping server (SIGTERM, SIGINT) waits for the requests in hand."""

# --- size bounds of a design, checked before any computation -----------------------------------
# Shared by the command line, the library's validation (gpcpid.gpc.law.check_gpc_settings, the
# controllers of gpcpid.controllers) and the HTTP API. Chosen from what a 2-core machine does in
# a few seconds (measured on the high-altitude plant; docs/reliability.md): the automatic design
# with p = 2000, m = 50 takes ~3 s, m = 100 up to ~10 s and m = 200 ~13 s (p = m = 2000 ran for
# minutes and ran out of memory); the full-order GPC takes ~4-6 s at 36-56 states (Ts = 1 ms,
# 0.5 ms), 14 s at 116 states (Ts = 0.2 ms) and over a minute at 216 (Ts = 0.1 ms).
MAX_PREDICTION_HORIZON = 2000
"""Largest prediction horizon ``p`` [samples] of every GPC design."""
MAX_CONTROL_HORIZON = 50
"""Largest control horizon ``m`` [samples] of every GPC design (its cost grows with ``m``)."""
MAX_FULL_ORDER_STATES = 64
"""Largest closed-loop order (:func:`gpcpid.resources.closed_loop_order`) of the full-order
GPC and the MPC, whose model holds every delay sample: bounds their sample time from below
(0.5 ms for the preset conditions' 10 ms delays)."""
MAX_PWPF_MIN_ON = 1000.0
"""Largest minimum on-time [s] of the PWPF valve (a run's duration bounds it further); keeps
its count of modulator samples an exact machine integer."""

# --- trajectories and the along-flight analysis (gpcpid trajectory, gpcpid.flight) -----------
DEFAULT_TRAJECTORY_PROFILE = "descent"
"""The point-mass profile of ``gpcpid trajectory`` (``descent``, ``ascent`` or ``glide``)."""
DEFAULT_TRAJECTORY_H0 = 48000.0
"""Initial altitude [m] of a generated trajectory (the paper flight's)."""
DEFAULT_TRAJECTORY_V0 = 300.0
"""Initial speed [m/s] of a generated trajectory (the paper flight's)."""
DEFAULT_TRAJECTORY_GAMMA: dict[str, float] = {"descent": -45.0, "ascent": 45.0, "glide": -3.0}
"""Flight-path angle [deg] of each profile when none is given (descent: the paper flight's)."""
DEFAULT_TRAJECTORY_BETA = 20000.0
"""Ballistic coefficient ``m / (C_D S)`` [kg/m^2] (the paper flight's)."""
DEFAULT_TRAJECTORY_THRUST_ACCEL = 0.0
"""Thrust per unit mass [m/s^2] along the velocity (0: unpowered)."""
DEFAULT_TRAJECTORY_MAX_DURATION = 3600.0
"""Longest generated flight [s] (the end when neither a final altitude nor a duration stops
it first)."""
DEFAULT_TRAJECTORY_DT = 0.1
"""Row spacing [s] of a generated trajectory (linear interpolation between rows is then
accurate to ~1e-5 relative in qbar on the paper flight)."""
TRAJECTORY_QBAR_TOLERANCE = 0.05
"""A trajectory file giving both ``qbar`` and ``altitude``: the largest relative difference
between its ``qbar`` and ``rho(altitude) speed^2 / 2`` of the atmosphere."""
MAX_TRAJECTORY_ROWS = 2_000_000
"""Most rows of a trajectory (file or generated)."""
DEFAULT_ALONG_POINTS = 2000
"""Frequencies of the along-flight analysis' grid per analysed sample (log-spaced, ``1e-4``
rad/s to ``pi/Ts``; the frozen-time margins are read on it as the exact check reads its own)."""
DEFAULT_ALONG_MAX_POINTS = 400
"""A flight of at most this many samples is analysed at every sample by the along-flight
analysis; a longer one at the stride ``ceil(n / DEFAULT_ALONG_MAX_POINTS)``, the schedule's
nodes added (~20-60 ms per analysed sample)."""
SCHEDULING_RATE_RULE = 0.1
"""The slowly-varying rule of thumb: the scheduling variables' relative rate of change over the
loop's crossover frequency should stay below ~0.1."""
