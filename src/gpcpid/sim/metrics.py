"""Closed-loop performance metrics, computed while the loop runs (streaming) or from traces.

Definitions (samples ``t_k = k Ts``, ``k = 0 .. N-1``, ``t_end = t_{N-1}``; error on the true
roll angle ``e_k = r_k - phi_k``; commands ``u_k`` are the controller outputs *after*
saturation, i.e. what the actuators receive, without input disturbances):

===========================  ================================================================
``iae``                      ``Ts * sum |e_k|``  (rectangle rule, deg s)
``ise``                      ``Ts * sum e_k^2``  (deg^2 s)
``itae``                     ``Ts * sum t_k |e_k|``  (deg s^2)
``overshoot``                ``100 * max(0, max_k s_k - 1)`` [%] with the normalised response
                             ``s_k = (phi_k - phi_0) / (r_end - phi_0)``: relative to the final
                             reference value ``r_end = r_{N-1}`` (measured from the initial
                             roll, 0 by default)
``rise_time``                ``t(s = rise_high) - t(s = rise_low)`` [s], first crossings of the
                             two levels (defaults 0.1 / 0.9), linearly interpolated between
                             samples; NaN if ``rise_high`` is never reached
``settling_time``            ``t_{j+1}`` with ``j`` the last sample where
                             ``|phi_k - r_end| > band * |r_end - phi_0|`` (default band 2 %);
                             0 if the roll never leaves the band, NaN if it is outside at the
                             last sample (not settled). Tracked streaming (last exit).
``steady_state_error``       mean of ``e_k`` over ``t_k >= t_end - steady_window``
                             (default last 10 s); NaN when the window reaches back to the
                             start of the run (``steady_window >= t_end``: it would hold the
                             transient, not a steady state), as are every steady-state
                             window metric below (:func:`unavailable_metrics` says why)
``error_variance``           population variance of ``e_k`` over the window
                             ``variance_window = (t0, t1)`` (default ``t0 = 20 s`` to the end,
                             i.e. after the initial transient); NaN if the window is empty
``energy_fin/_thruster``     ``Ts * sum u_k^2`` (deg^2 s). The paper's "signal energy" is not
                             defined there (an open point); this is the stated choice.
``rms_fin/_thruster``        ``sqrt(mean u_k^2)`` (deg)
``max_abs_fin/_thruster``    ``max |u_k|`` (deg)
``propellant_thruster``      ``Ts * sum |u_thruster_k|`` (deg s): the valve's integrated opening,
                             proportional to the propellant used (impulse = K times this)
``steady_state_thruster``    mean thruster command over the steady-state window (deg): a
                             valve held open at rest spends propellant for nothing
``saturated_fin/_thruster``  fraction of samples where the command sits at a finite limit
                             (``u_k >= u_max`` or ``u_k <= u_min``); 0 for an unused actuator
``limit_cycle_deg``          half the peak-to-peak roll over the steady-state window
                             (``(max phi_k - min phi_k) / 2`` for ``t_k >= t_end -
                             steady_window``): the amplitude of the limit cycle the on/off
                             valve leaves after settling (any residual motion for the
                             continuous valve: ~0 once settled, noise-driven with noise)
``thruster_firings``         on/off valve: number of valve openings (pulses started, a direct
                             reversal counts as a new one). NaN for the continuous valve
``thruster_on_time_s``       on/off valve: total time the valve is open [s], on the
                             modulator's grid (propellant used = ``F_max`` times this;
                             ``propellant_thruster = limit * thruster_on_time_s``). NaN for
                             the continuous valve
``thruster_min_pulse_s``     on/off valve: the shortest completed pulse [s] (one still open at
                             the end of the run is not counted); NaN if none completed or for
                             the continuous valve
``diverged``                 the run was stopped: roll or sensor reading non-finite or
                             ``|phi| > bound`` (default 1e4 deg)
``divergence_time``          time of the sample at which the run was stopped (NaN otherwise)
===========================  ================================================================

With the on/off valve (``thruster="pwpf"``) every thruster command metric above
(``energy_, rms_, max_abs_, propellant_, steady_state_thruster``) is taken from the valve
command actually applied, integrated exactly on the modulator's sub-grid; ``saturated_thruster``
stays the fraction of control samples where the autopilot's thruster command sits at its
limit (the valve is then held open).

The step-response metrics (overshoot, rise, settling) are meaningful for a step reference;
they are computed for any reference with the definitions above, and are NaN when
``r_end == phi_0``.

A diverged run is *not* integrated past the divergence sample; its cost-like metrics
(``iae, ise, itae, error_variance, energy_*, rms_*, max_abs_*, propellant_thruster,
thruster_on_time_s``) are reported as ``+inf`` and the others (``overshoot, rise_time,
settling_time, steady_state_error, saturated_*, limit_cycle_deg, thruster_firings,
thruster_min_pulse_s``) as NaN,
always together with ``diverged = True``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, fields
from typing import Any, ClassVar

import numpy as np

from gpcpid.defaults import DEFAULT_SETTLING_BAND
from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.sim.layout import ACC

__all__ = ["METRIC_NAMES", "STEADY_WINDOW_METRICS", "MetricOptions", "Metrics",
           "metrics_from_trace", "unavailable_metrics"]

_COST = ("iae", "ise", "itae", "error_variance", "energy_fin", "energy_thruster", "rms_fin",
         "rms_thruster", "max_abs_fin", "max_abs_thruster", "propellant_thruster",
         "thruster_on_time_s")
_NAN_IF_DIVERGED = ("overshoot", "rise_time", "settling_time", "steady_state_error",
                    "saturated_fin", "saturated_thruster", "steady_state_thruster",
                    "limit_cycle_deg", "thruster_firings", "thruster_min_pulse_s")


@dataclass(frozen=True)
class MetricOptions:
    """Thresholds and windows of the metrics (times in seconds)."""

    rise_low: float = 0.1
    rise_high: float = 0.9
    settling_band: float = DEFAULT_SETTLING_BAND
    steady_window: float = 10.0
    variance_window: tuple[float, float | None] = (20.0, None)

    def __post_init__(self) -> None:
        lo = check_finite("metrics.rise_low", self.rise_low)
        hi = check_finite("metrics.rise_high", self.rise_high)
        if not 0.0 <= lo < hi <= 1.0:
            raise InputError("metrics.rise_low/rise_high", "must satisfy 0 <= low < high <= 1",
                             (self.rise_low, self.rise_high))
        b = check_positive("metrics.settling_band", self.settling_band)
        if b >= 1:
            raise InputError("metrics.settling_band", "must be in (0, 1)", self.settling_band)
        check_nonneg("metrics.steady_window", self.steady_window)
        vw = self.variance_window
        if not isinstance(vw, (tuple, list)) or len(vw) != 2:
            raise InputError("metrics.variance_window", "must be a pair (t0, t1 or None)", vw)
        check_nonneg("metrics.variance_window[0]", vw[0])
        if vw[1] is not None and check_finite("metrics.variance_window[1]", vw[1]) <= vw[0]:
            raise InputError("metrics.variance_window", "must satisfy t0 < t1", vw)
        object.__setattr__(self, "variance_window",
                           (float(vw[0]), None if vw[1] is None else float(vw[1])))

    def windows(self, n: int, Ts: float) -> tuple[int, int, int]:
        """Sample indices ``(k_ss0, k_var0, k_var1)``: the steady-state window is
        ``k >= k_ss0``, the variance window ``k_var0 <= k < k_var1``."""
        last = n - 1
        k_ss0 = math.ceil(last - self.steady_window / Ts - 1e-9)
        if k_ss0 <= 0:  # the window reaches the start: no steady state to measure (empty)
            k_ss0 = n
        t0, t1 = self.variance_window
        k_v0 = max(0, math.ceil(t0 / Ts - 1e-9))
        k_v1 = n if t1 is None else min(n, math.floor(t1 / Ts + 1e-9) + 1)
        return k_ss0, min(k_v0, n), max(k_v1, 0)

    def to_dict(self) -> dict[str, Any]:
        return {"rise_low": self.rise_low, "rise_high": self.rise_high,
                "settling_band": self.settling_band, "steady_window": self.steady_window,
                "variance_window": list(self.variance_window)}


@dataclass(frozen=True)
class Metrics:
    """Metrics of a batch: every field is a read-only array of shape ``(batch,)``.
    Definitions: module docstring of :mod:`gpcpid.sim.metrics`."""

    iae: np.ndarray
    ise: np.ndarray
    itae: np.ndarray
    overshoot: np.ndarray
    rise_time: np.ndarray
    settling_time: np.ndarray
    steady_state_error: np.ndarray
    error_variance: np.ndarray
    energy_fin: np.ndarray
    energy_thruster: np.ndarray
    rms_fin: np.ndarray
    rms_thruster: np.ndarray
    max_abs_fin: np.ndarray
    max_abs_thruster: np.ndarray
    saturated_fin: np.ndarray
    saturated_thruster: np.ndarray
    diverged: np.ndarray
    divergence_time: np.ndarray
    propellant_thruster: np.ndarray
    steady_state_thruster: np.ndarray
    limit_cycle_deg: np.ndarray
    thruster_firings: np.ndarray
    thruster_on_time_s: np.ndarray
    thruster_min_pulse_s: np.ndarray
    options: MetricOptions = field(default_factory=MetricOptions)

    NAMES: ClassVar[tuple[str, ...]] = ()

    def __post_init__(self) -> None:
        for f in fields(self):
            if f.name == "options":
                continue
            a = np.array(getattr(self, f.name), dtype=bool if f.name == "diverged" else float)
            a = np.atleast_1d(a)
            a.setflags(write=False)
            object.__setattr__(self, f.name, a)

    def __len__(self) -> int:
        return int(self.iae.shape[0])

    def run(self, i: int = 0) -> dict[str, float | bool]:
        """Metrics of run ``i`` as a plain dict (``diverged`` a bool)."""
        out: dict[str, float | bool] = {}
        for name in METRIC_NAMES:
            v = getattr(self, name)[i]
            out[name] = bool(v) if name == "diverged" else float(v)
        return out

    def columns(self) -> dict[str, np.ndarray]:
        """``{name: array}`` for every metric (for DataFrames / parquet)."""
        return {name: getattr(self, name) for name in METRIC_NAMES}

    def take(self, idx: Any) -> Metrics:
        return Metrics(**{n: getattr(self, n)[idx] for n in METRIC_NAMES}, options=self.options)

    @staticmethod
    def concat(parts: list[Metrics]) -> Metrics:
        if not parts:
            raise InputError("metrics", "need at least one part to concatenate")
        return Metrics(**{n: np.concatenate([getattr(p, n) for p in parts])
                          for n in METRIC_NAMES}, options=parts[0].options)


METRIC_NAMES: tuple[str, ...] = tuple(f.name for f in fields(Metrics) if f.name != "options")
Metrics.NAMES = METRIC_NAMES


STEADY_WINDOW_METRICS = ("steady_state_error", "steady_state_thruster", "limit_cycle_deg")
"""The metrics taken over the steady-state window (``MetricOptions.steady_window``)."""


def unavailable_metrics(options: MetricOptions, n_samples: int, Ts: float
                        ) -> dict[str, str]:
    """``{metric: reason}`` for the window metrics a run of ``n_samples`` samples at ``Ts``
    cannot compute (they are NaN, ``null`` in JSON): a steady-state window that reaches back
    to the start of the run, a variance window that holds no sample."""
    t_end = (n_samples - 1) * Ts
    k_ss0, k_v0, k_v1 = options.windows(n_samples, Ts)
    out: dict[str, str] = {}
    if k_ss0 >= n_samples:
        why = (f"the steady-state window ({options.steady_window:g} s) is not shorter than "
               f"the run ({t_end:g} s): no steady state to measure")
        out.update(dict.fromkeys(STEADY_WINDOW_METRICS, why))
    if k_v1 <= k_v0:
        t0, t1 = options.variance_window
        win = f"{t0:g} s to {'the end' if t1 is None else f'{t1:g} s'}"
        out["error_variance"] = (f"the variance window ({win}) holds no sample of the run "
                                 f"(0 to {t_end:g} s)")
    return out


def finalize(acc: np.ndarray, *, Ts: float, options: MetricOptions, n_samples: int) -> Metrics:
    """Turn the kernel's raw accumulators (``(batch, len(ACC))``, see
    :data:`gpcpid.sim.layout.ACC`) into :class:`Metrics`. Pure numpy, vectorised over the batch."""
    a = {name: acc[:, j] for j, name in enumerate(ACC)}
    N = float(n_samples)
    div = a["diverged"] > 0.5
    amp = a["amp"]
    have_amp = amp != 0.0
    with np.errstate(invalid="ignore", divide="ignore"):
        overshoot = np.where(have_amp, 100.0 * np.maximum(0.0, a["max_s"] - 1.0), np.nan)
        rise = np.where(have_amp, a["t_hi"] - a["t_lo"], np.nan)
        kout = a["k_last_out"]
        settle = np.where(kout < 0, 0.0, np.where(kout >= N - 1, np.nan, (kout + 1.0) * Ts))
        settle = np.where(have_amp, settle, np.nan)
        sse = np.where(a["ss_n"] > 0, a["ss_sum"] / a["ss_n"], np.nan)
        vn = a["var_n"]
        mean_d = a["var_sum"] / vn
        var = np.where(vn > 0, np.maximum(a["var_sumsq"] / vn - mean_d * mean_d, 0.0), np.nan)
        out = {
            "iae": Ts * a["sum_abs_e"],
            "ise": Ts * a["sum_sq_e"],
            "itae": Ts * Ts * a["sum_k_abs_e"],
            "overshoot": overshoot,
            "rise_time": rise,
            "settling_time": settle,
            "steady_state_error": sse,
            "error_variance": var,
            "energy_fin": Ts * a["u2_fin"],
            "energy_thruster": Ts * a["u2_thr"],
            "rms_fin": np.sqrt(a["u2_fin"] / N),
            "rms_thruster": np.sqrt(a["u2_thr"] / N),
            "max_abs_fin": a["umax_fin"].copy(),
            "max_abs_thruster": a["umax_thr"].copy(),
            "saturated_fin": a["sat_fin"] / N,
            "saturated_thruster": a["sat_thr"] / N,
            "propellant_thruster": Ts * a["uabs_thr"],
            "steady_state_thruster": np.where(a["ss_n"] > 0, a["ss_uthr"] / a["ss_n"], np.nan),
            "limit_cycle_deg": np.where(a["ss_n"] > 0, 0.5 * (a["lc_max"] - a["lc_min"]),
                                        np.nan),
        }
        valve = a["valve"] > 0.5
        out["thruster_firings"] = np.where(valve, a["fire_thr"], np.nan)
        out["thruster_on_time_s"] = np.where(valve, a["on_thr"], np.nan)
        out["thruster_min_pulse_s"] = np.where(valve & np.isfinite(a["minpulse_thr"]),
                                               a["minpulse_thr"], np.nan)
    for name in _COST:
        out[name] = np.where(div, np.inf, out[name])
    for name in _NAN_IF_DIVERGED:
        out[name] = np.where(div, np.nan, out[name])
    out["diverged"] = div
    out["divergence_time"] = np.where(div, a["n_steps"] * Ts, np.nan)
    return Metrics(**out, options=options)


def metrics_from_trace(t: np.ndarray, reference: np.ndarray, roll: np.ndarray,
                       u_fin: np.ndarray, u_thruster: np.ndarray, *,
                       limits_fin: tuple[float, float] = (-math.inf, math.inf),
                       limits_thruster: tuple[float, float] = (-math.inf, math.inf),
                       options: MetricOptions | None = None,
                       valve_dt: float | None = None) -> dict[str, float | bool]:
    """Reference implementation (plain numpy, whole traces in memory) of the same definitions
    for one non-diverged run; used to check the streaming metrics.

    ``valve_dt``: for an on/off valve whose ``u_thruster`` is given at its own (modulator)
    rate, the sample time of that grid; the valve metrics (``thruster_*``) are then counted
    from it (NaN otherwise). The other metrics use the samples ``t``, so give the trace at
    the control rate with ``valve_dt = Ts`` (modulator at the control rate)."""
    opt = options or MetricOptions()
    t = np.asarray(t, float)
    r = np.asarray(reference, float)
    y = np.asarray(roll, float)
    uf = np.asarray(u_fin, float)
    ut = np.asarray(u_thruster, float)
    N = t.size
    Ts = float(t[1] - t[0])
    e = r - y
    k_ss0, k_v0, k_v1 = opt.windows(N, Ts)
    rend, y0 = r[-1], y[0]
    A = rend - y0
    out: dict[str, float | bool] = {
        "iae": Ts * float(np.sum(np.abs(e))),
        "ise": Ts * float(np.sum(e * e)),
        "itae": Ts * float(np.sum(t * np.abs(e))),
    }
    if A != 0:
        s = (y - y0) / A
        out["overshoot"] = 100.0 * max(0.0, float(s.max()) - 1.0)

        def cross(level: float) -> float:
            idx = np.nonzero(s >= level)[0]
            if idx.size == 0:
                return math.nan
            k = int(idx[0])
            if k == 0:
                return 0.0
            return Ts * (k - 1 + (level - s[k - 1]) / (s[k] - s[k - 1]))

        out["rise_time"] = cross(opt.rise_high) - cross(opt.rise_low)
        outside = np.nonzero(np.abs(y - rend) > opt.settling_band * abs(A))[0]
        if outside.size == 0:
            out["settling_time"] = 0.0
        elif outside[-1] == N - 1:
            out["settling_time"] = math.nan
        else:
            out["settling_time"] = float(t[outside[-1] + 1])
    else:
        out["overshoot"] = out["rise_time"] = out["settling_time"] = math.nan
    nan = math.nan
    out["steady_state_error"] = float(np.mean(e[k_ss0:])) if k_ss0 < N else nan
    w = e[k_v0:k_v1]
    out["error_variance"] = float(np.var(w)) if w.size else math.nan
    for name, u, (lo, hi) in (("fin", uf, limits_fin), ("thruster", ut, limits_thruster)):
        out[f"energy_{name}"] = Ts * float(np.sum(u * u))
        out[f"rms_{name}"] = float(np.sqrt(np.mean(u * u)))
        out[f"max_abs_{name}"] = float(np.max(np.abs(u)))
        out[f"saturated_{name}"] = float(np.mean((u >= hi) | (u <= lo)))
    out["diverged"] = False
    out["divergence_time"] = math.nan
    out["propellant_thruster"] = Ts * float(np.sum(np.abs(ut)))
    out["steady_state_thruster"] = float(np.mean(ut[k_ss0:])) if k_ss0 < N else nan
    yw = y[k_ss0:]
    out["limit_cycle_deg"] = 0.5 * float(np.max(yw) - np.min(yw)) if yw.size else nan
    out["thruster_firings"] = out["thruster_on_time_s"] = out["thruster_min_pulse_s"] = nan
    if valve_dt is not None:
        o = np.sign(ut)
        prev = np.concatenate([[0.0], o[:-1]])
        out["thruster_firings"] = float(np.sum((o != 0) & (o != prev)))
        out["thruster_on_time_s"] = valve_dt * float(np.count_nonzero(o))
        lengths = []
        run_len = 0
        for j in range(o.size):
            if j > 0 and o[j] != o[j - 1] and o[j - 1] != 0:
                lengths.append(run_len)
            run_len = run_len + 1 if (j > 0 and o[j] == o[j - 1]) else 1
        out["thruster_min_pulse_s"] = valve_dt * min(lengths) if lengths else nan
    return out
