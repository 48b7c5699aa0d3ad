"""The along-flight analysis: the frozen-time loop at samples of a flight, and the scheduling
rate (python-control's split: this module computes, :mod:`gpcpid.flight.plots` draws).

At each analysed sample ``k`` the plant is frozen (``plants[k]``, a
:class:`~gpcpid.plant.roll.RollPlant`) and the loop closed with that sample's controllers
(``controllers[k]``: ``{channel: DiscretePid}``, as :func:`gpcpid.sim.simulate.simulate` takes
them; their linear part ``u = Cr r - Cy y`` from
:func:`gpcpid.control.pid.pid_tf_coefficients`, so a measurement filter flows in). The
quantities are those of the single-point analysis, by the same functions:

* ``stable``: the closed-loop eigenvalues of the full-order loop inside the unit circle
  (:meth:`gpcpid.analysis.freqresp.RollPlantResponse.closed_loop_poles`, the realisation of
  :func:`gpcpid.analysis.closed_loop.closed_loop_poles`, the test of
  :attr:`gpcpid.gpc.autopilot.AutopilotDesign.stable`);
* ``ms`` / ``mt``: the peaks of ``|S|`` and ``|T|`` of the loop broken at the sensor on the
  grid, ``Ms`` refined by :func:`gpcpid.analysis.peaks.refine_peak_parabola`;
* ``gm_db[where]`` / ``pm_deg[where]``: the smallest gain margin (up or down) [dB] and the
  smallest phase margin [deg] over every crossover of the loop broken at ``where``
  (``"sensor"`` and each actuator's input with the other loop closed), by
  :func:`gpcpid.analysis.specification.grid_margins`, the exact check's
  (:func:`gpcpid.gpc.verify.check_specification`) reading on the same kind of grid;
* ``disk[where]``: the balanced (skew 0) loop-at-a-time disk margin ``alpha``
  (:func:`gpcpid.analysis.disk_margins.disk_margin`; ``nan`` when unstable);
* ``wc``: the loop's crossover, the highest frequency where ``|L| = 1`` at the sensor
  (log-interpolated on the grid, as :meth:`gpcpid.gpc.autopilot.AutopilotDesign.loop_crossover`
  reads it);
* ``noise``: the largest command noise RMS as a fraction of its cap under the specification's
  sensor noise (:func:`gpcpid.analysis.specification.noise_ratio`; the actuators' ``limit`` is
  the cap's scale);
* ``meets[name]``: each constraint of the :class:`~gpcpid.analysis.specification.
  LoopSpecification` (``stable``, ``ms``, ``mt``, ``noise_cap``, ``margins``; the set-point
  overshoot is a time-domain quantity, measured by the flight itself, not here).

The loop's frequency response is evaluated per analysed sample on the grid of
``n_grid`` (:data:`~gpcpid.defaults.DEFAULT_ALONG_POINTS`) log-spaced frequencies from
``1e-4`` rad/s to ``pi/Ts`` (the plant discretised exactly with its delays,
:class:`gpcpid.analysis.freqresp.RollPlantResponse`, which also gives the eigenvalues). That
costs ~20-60 ms per sample, so a 100-s flight at ``Ts = 0.01`` (10 000 samples) is not analysed
at every sample: :func:`along_flight` analyses every ``stride``-th sample (default: every sample
of a flight of at most :data:`MAX_POINTS` samples, else ``ceil(n / MAX_POINTS)``: at most
~400 samples, ~10 s), the last one, and every sample in ``nodes`` (the samples where the flight
crosses a node of its schedule: :func:`node_indices`).

The **scheduling rate** is computed at every sample (it is cheap): ``|d ln A1/dt|``,
``|dA2/dt|`` and ``|d ln KA3/dt|`` by :func:`numpy.gradient` in time (second order), and, for
each actuator in use, the rate of change of its rigid-body response at the loop's crossover,
``|d ln G_i(j wc)/dt| = |d ln b_i/dt - (dA2/dt) / (j wc + A2)|`` (``G_i = b_i / (s (s + A2))``,
``b = A1`` or ``KA3``). ``ratio`` is the largest of these over ``wc``: the relative change of
the plant per radian of the loop's bandwidth, which the slowly-varying rule of thumb wants
below ~0.1 (:data:`~gpcpid.defaults.SCHEDULING_RATE_RULE`); a frozen-time analysis means little
where it is not.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.analysis.closed_loop import spectral_radius
from gpcpid.analysis.disk_margins import disk_margin
from gpcpid.analysis.freqresp import (
    ControllerResponse,
    RollPlantResponse,
    frequency_grid,
    input_loop,
    sensor_loop,
)
from gpcpid.analysis.peaks import refine_peak_parabola
from gpcpid.analysis.specification import LoopSpecification, grid_margins, noise_ratio
from gpcpid.control.pid import DiscretePid, pid_tf_coefficients
from gpcpid.defaults import DEFAULT_ALONG_MAX_POINTS, DEFAULT_ALONG_POINTS, SCHEDULING_RATE_RULE
from gpcpid.errors import InputError, check_positive
from gpcpid.plant.roll import CHANNELS, RollPlant

__all__ = ["MAX_POINTS", "W_MIN", "AlongFlight", "SchedulingRate", "along_flight",
           "analysis_indices", "node_indices", "scheduling_rate", "write_along_csv"]

MAX_POINTS = DEFAULT_ALONG_MAX_POINTS
"""A flight of at most this many samples is analysed at every sample; a longer one at a stride
that keeps about this many (:func:`analysis_indices`;
:data:`~gpcpid.defaults.DEFAULT_ALONG_MAX_POINTS`)."""
W_MIN = 1e-4
"""Lowest frequency [rad/s] of the analysis grid (the exact check's)."""


@dataclass(frozen=True, eq=False)
class SchedulingRate:
    """How fast the plant moves, at every sample (module docstring).

    Attributes
    ----------
    t : numpy.ndarray
        Sample times [s].
    A1, A2, KA3 : numpy.ndarray
        The frozen plants' coefficients.
    rate_A1, rate_KA3 : numpy.ndarray
        ``|d ln A1/dt|``, ``|d ln KA3/dt|`` [1/s] (0 where the coefficient is 0 throughout).
    rate_A2 : numpy.ndarray
        ``|dA2/dt|`` [1/s^2].
    """

    t: np.ndarray
    A1: np.ndarray
    A2: np.ndarray
    KA3: np.ndarray
    rate_A1: np.ndarray  # noqa: N815 (the paper's coefficient names)
    rate_A2: np.ndarray  # noqa: N815
    rate_KA3: np.ndarray  # noqa: N815

    def plant_rate(self, wc: np.ndarray, channels: Sequence[str], idx: np.ndarray | None = None
                   ) -> np.ndarray:
        """``max_i |d ln G_i(j wc)/dt|`` [1/s] over the ``channels`` at the samples ``idx``
        (all by default), with ``wc`` the loop's crossover there (module docstring)."""
        k = np.arange(self.t.size) if idx is None else np.asarray(idx)
        dA2 = _gradient(self.A2, self.t)[k]
        with np.errstate(all="ignore"):
            pole = dA2 / (1j * np.asarray(wc, dtype=float) + self.A2[k])
            out = np.zeros(k.size)
            for ch in channels:
                b = self.A1 if ch == "fin" else self.KA3
                out = np.maximum(out, np.abs(_log_rate(b, self.t)[k] - pole))
        return out


def _gradient(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``dx/dt`` by :func:`numpy.gradient` (second order inside and at the ends); exactly 0
    for a constant ``x`` (not the rounding of unevenly rounded sample times)."""
    if t.size < 2 or np.all(x == x[0]):
        return np.zeros_like(x)
    return np.gradient(x, t, edge_order=2 if t.size > 2 else 1)


def _log_rate(x: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``d ln|x|/dt`` (signed; 0 where ``x`` is 0)."""
    if t.size < 2:
        return np.zeros_like(x)
    with np.errstate(all="ignore"):
        r = _gradient(x, t) / x
    return np.where(x != 0.0, r, 0.0)


def scheduling_rate(plants: Sequence[RollPlant], times: Any) -> SchedulingRate:
    """:class:`SchedulingRate` of the frozen plants at ``times`` [s] (strictly increasing)."""
    t = np.asarray(times, dtype=float)
    if t.ndim != 1 or t.size != len(plants) or t.size == 0:
        raise InputError("times", f"must be {len(plants)} times, one per plant", np.shape(t))
    if not np.all(np.isfinite(t)) or np.any(np.diff(t) <= 0):
        raise InputError("times", "must be finite and strictly increasing [s]")
    A1 = np.array([p.A1 for p in plants], dtype=float)
    A2 = np.array([p.A2 for p in plants], dtype=float)
    KA3 = np.array([p.KA3 for p in plants], dtype=float)
    dA2 = _gradient(A2, t)
    return SchedulingRate(t=t, A1=A1, A2=A2, KA3=KA3, rate_A1=np.abs(_log_rate(A1, t)),
                          rate_A2=np.abs(dA2), rate_KA3=np.abs(_log_rate(KA3, t)))


def node_indices(values: Any, levels: Any) -> np.ndarray:
    """The samples nearest to where ``values`` (a scheduling variable along the flight, e.g.
    ``qbar`` at each sample) crosses or touches each of ``levels`` (the schedule's nodes of that
    variable), sorted, unique."""
    v = np.asarray(values, dtype=float)
    out: set[int] = set()
    for lev in np.atleast_1d(np.asarray(levels, dtype=float)):
        d = v - lev
        out.update(int(i) for i in np.flatnonzero(d == 0.0))
        for i in np.flatnonzero(d[:-1] * d[1:] < 0.0):
            out.add(int(i) if abs(d[i]) <= abs(d[i + 1]) else int(i) + 1)
    return np.array(sorted(out), dtype=np.int64)


def analysis_indices(n: int, stride: int | None = None, nodes: Any = ()) -> np.ndarray:
    """The samples :func:`along_flight` analyses of a flight of ``n`` samples: every
    ``stride``-th from 0 (default: 1 for ``n <= MAX_POINTS``, else ``ceil(n / MAX_POINTS)``),
    the last one and every sample in ``nodes``."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InputError("n", "must be an integer >= 1 (samples)", n)
    if stride is None:
        stride = 1 if n <= MAX_POINTS else math.ceil(n / MAX_POINTS)
    if isinstance(stride, bool) or not isinstance(stride, (int, np.integer)) or stride < 1:
        raise InputError("stride", "must be an integer >= 1 (samples)", stride)
    nd = np.atleast_1d(np.asarray(nodes, dtype=np.int64)) if np.size(nodes) else \
        np.zeros(0, dtype=np.int64)
    if nd.size and (nd.min() < 0 or nd.max() >= n):
        raise InputError("nodes", f"must be sample indices in [0, {n - 1}]", nd.tolist()[:5])
    return np.unique(np.concatenate([np.arange(0, n, int(stride)), [n - 1], nd]))


@dataclass(frozen=True, eq=False)
class AlongFlight:
    """The frozen-time loop at the analysed samples of a flight (module docstring).

    Attributes
    ----------
    t, index : numpy.ndarray
        The analysed samples' times [s] and indices into the flight's samples.
    channels : tuple of str
        The actuators in use (of the first sample's controllers).
    breaks : tuple of str
        The loop's break points: ``"sensor"`` and, with two actuators, each actuator's input.
    stable : numpy.ndarray of bool
    ms, mt : numpy.ndarray
        Peaks of ``|S|`` and ``|T|`` at the sensor (``inf`` when unstable).
    wc : numpy.ndarray
        The loop's crossover [rad/s] (``nan`` if none).
    gm_db, pm_deg, disk : dict of str to numpy.ndarray
        Per break point: smallest gain margin up or down [dB], smallest phase margin [deg]
        (``nan`` when unstable) and the loop-at-a-time disk margin ``alpha`` (``nan`` when
        unstable).
    noise : numpy.ndarray
        Largest command noise RMS over its cap (0 without the specification's sensor noise).
    rate : SchedulingRate
        At every sample of the flight.
    plant_rate, ratio : numpy.ndarray
        At the analysed samples: ``max_i |d ln G_i(j wc)/dt|`` [1/s] and that over ``wc``.
    spec : LoopSpecification or None
    meets : dict of str to numpy.ndarray of bool
        Each constraint of ``spec`` (``stable`` always).
    """

    t: np.ndarray
    index: np.ndarray
    channels: tuple[str, ...]
    breaks: tuple[str, ...]
    stable: np.ndarray
    ms: np.ndarray
    mt: np.ndarray
    wc: np.ndarray
    gm_db: dict[str, np.ndarray]
    pm_deg: dict[str, np.ndarray]
    disk: dict[str, np.ndarray]
    noise: np.ndarray
    rate: SchedulingRate
    plant_rate: np.ndarray
    ratio: np.ndarray
    spec: LoopSpecification | None = None
    meets: dict[str, np.ndarray] = field(default_factory=dict)

    @property
    def passes(self) -> np.ndarray:
        """Whether every constraint holds, per analysed sample."""
        out = np.ones(self.t.size, dtype=bool)
        for v in self.meets.values():
            out &= v
        return out

    @property
    def slowly_varying(self) -> np.ndarray:
        """``ratio <= SCHEDULING_RATE_RULE`` per analysed sample."""
        return self.ratio <= SCHEDULING_RATE_RULE

    def columns(self) -> dict[str, np.ndarray]:
        """The table of ``along.csv``: one row per analysed sample."""
        k = self.index
        cols: dict[str, np.ndarray] = {
            "t": self.t, "sample": k, "A1": self.rate.A1[k], "A2": self.rate.A2[k],
            "KA3": self.rate.KA3[k], "stable": self.stable, "ms": self.ms, "mt": self.mt,
            "wc": self.wc}
        for where in self.breaks:
            cols[f"gm_db_{where}"] = self.gm_db[where]
            cols[f"pm_deg_{where}"] = self.pm_deg[where]
            cols[f"disk_{where}"] = self.disk[where]
        cols["noise"] = self.noise
        cols.update({"rate_A1": self.rate.rate_A1[k], "rate_A2": self.rate.rate_A2[k],
                     "rate_KA3": self.rate.rate_KA3[k], "plant_rate": self.plant_rate,
                     "ratio": self.ratio})
        cols.update({f"meets_{name}": v for name, v in self.meets.items()})
        cols["passes"] = self.passes
        return cols

    def to_frame(self):
        """:meth:`columns` as a pandas DataFrame."""
        import pandas as pd  # heavy: pandas, only for the DataFrame API

        return pd.DataFrame(self.columns())

    def summary(self) -> dict[str, Any]:
        """The worst values along the flight (JSON-ready)."""
        def worst(a: np.ndarray, low: bool) -> float | None:
            f = a[np.isfinite(a)]
            return None if f.size == 0 else float(f.min() if low else f.max())

        return {"samples": int(self.t.size), "all_stable": bool(self.stable.all()),
                "ms_max": worst(self.ms, False),
                "gm_db_min": {w: worst(v, True) for w, v in self.gm_db.items()},
                "pm_deg_min": {w: worst(v, True) for w, v in self.pm_deg.items()},
                "disk_min": {w: worst(v, True) for w, v in self.disk.items()},
                "ratio_max": worst(self.ratio, False),
                "spec": None if self.spec is None else self.spec.to_dict(),
                "all_pass": bool(self.passes.all()),
                "fail_times": [float(x) for x in self.t[~self.passes][:20]]}


def write_along_csv(a: AlongFlight, path: str | Path) -> Path:
    """Write :meth:`AlongFlight.columns` as CSV (full float precision; booleans 0/1)."""
    p = Path(path)
    cols = a.columns()
    with open(p, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh, lineterminator="\n")
        w.writerow(list(cols))
        for i in range(a.t.size):
            w.writerow([_cell(c[i]) for c in cols.values()])
    return p


def _cell(v: Any) -> str:
    if isinstance(v, (bool, np.bool_)):
        return str(int(v))
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    return repr(float(v))


# ----------------------------------------------------------------------------- one sample
def _controller_coefficients(ctl: Mapping[str, DiscretePid], Ts: float
                             ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for ch in CHANNELS:
        if ch not in ctl:
            continue
        pid = ctl[ch]
        if not isinstance(pid, DiscretePid):
            raise InputError(f"controllers.{ch}", "must be a gpcpid.control.pid.DiscretePid",
                             type(pid).__name__)
        if not math.isclose(pid.Ts, Ts, rel_tol=1e-12):
            raise InputError(f"controllers.{ch}.Ts", f"must equal Ts = {Ts}", pid.Ts)
        out[ch] = pid_tf_coefficients(pid.gains, Ts, setpoint_weight=pid.setpoint_weight,
                                      derivative_on=pid.derivative_on, post=pid.post)[1]
    if not out:
        raise InputError("controllers", "must hold a DiscretePid for 'fin' and/or 'thruster'")
    return out


def _crossover(w: np.ndarray, L: np.ndarray) -> float:
    """The highest ``|L| = 1`` crossing, log-interpolated (``nan`` if none)."""
    with np.errstate(all="ignore"):
        lm = np.log(np.abs(L))
    idx = np.flatnonzero(np.sign(lm[:-1]) * np.sign(lm[1:]) < 0)
    if idx.size == 0:
        return math.nan
    i = int(idx[-1])
    lw = np.log(w)
    f = lm[i] / (lm[i] - lm[i + 1])
    return float(np.exp(lw[i] + f * (lw[i + 1] - lw[i])))


def _one(plant: RollPlant, cy: dict[str, tuple[np.ndarray, np.ndarray]], Ts: float,
         w: np.ndarray, spec: LoopSpecification | None) -> dict[str, Any]:
    """Every quantity of one frozen sample (module docstring)."""
    resp = RollPlantResponse(plant, Ts)
    stable = bool(spectral_radius(resp.closed_loop_poles(cy)) < 1.0)
    _, G2 = resp.at(w)
    chans = list(cy)
    G = G2[[0 if ch == "fin" else 1 for ch in chans]]
    cr = [ControllerResponse.from_coeffs(cy[ch][0], cy[ch][1], Ts) for ch in chans]
    rows = [0 if ch == "fin" else 1 for ch in chans]
    Cu = np.array([c(w) for c in cr])
    with np.errstate(all="ignore"):
        parts = Cu * G
        loops = {"sensor": sensor_loop(parts)}
        if len(chans) == 2:
            loops.update({ch: input_loop(parts, i) for i, ch in enumerate(chans)})
        L = loops["sensor"]
        S = np.abs(1.0 / (1.0 + L))
        T = np.abs(L / (1.0 + L))
        gm, pm = grid_margins(np.array(list(loops.values())))

        def s_exact(x: np.ndarray) -> np.ndarray:
            xs = np.atleast_1d(x)
            gx = resp(xs)
            lx = sum(c(xs) * gx[r] for c, r in zip(cr, rows, strict=True))
            return np.abs(1.0 / (1.0 + lx))

        ms = refine_peak_parabola(w, S, s_exact)[0] if np.all(np.isfinite(S)) else math.inf
        mt = float(np.max(T)) if np.all(np.isfinite(T)) else math.inf
        noise = 0.0
        if spec is not None and spec.noise_active:
            limits = [plant.actuator(ch).limit for ch in chans]
            noise = float(noise_ratio(Cu[None], G, w, Ts, spec, limits)[0])
    out = {"stable": stable, "ms": float(ms) if stable else math.inf,
           "mt": mt if stable else math.inf, "wc": _crossover(w, L), "noise": noise}
    for j, where in enumerate(loops):
        out[f"gm_{where}"] = float(gm[j]) if stable else math.nan
        out[f"pm_{where}"] = float(pm[j]) if stable else math.nan
        out[f"disk_{where}"] = float(disk_margin(w, loops[where], stable=stable).alpha)
    return out


def _meets(spec: LoopSpecification | None, res: dict[str, np.ndarray],
           breaks: tuple[str, ...]) -> dict[str, np.ndarray]:
    st = res["stable"]
    out = {"stable": st.copy()}
    if spec is None:
        return out
    out["ms"] = st & (res["ms"] <= spec.ms)
    if spec.mt is not None:
        out["mt"] = st & (res["mt"] <= spec.mt)
    if spec.noise_active:
        out["noise_cap"] = st & (res["noise"] <= 1.0)
    if spec.margins_active:
        ok = st.copy()
        for where in breaks:
            ok &= (res[f"gm_{where}"] >= spec.gain_margin_db) & \
                (res[f"pm_{where}"] >= spec.phase_margin_deg)
        out["margins"] = ok
    return out


def along_flight(plants: Sequence[RollPlant],
                 controllers: Mapping[str, DiscretePid] | Sequence[Mapping[str, DiscretePid]],
                 Ts: float, *, times: Any, spec: LoopSpecification | None = None,
                 stride: int | None = None, nodes: Any = (),
                 n_grid: int = DEFAULT_ALONG_POINTS) -> AlongFlight:
    """The frozen-time loop along a flight (module docstring).

    Parameters
    ----------
    plants : sequence of RollPlant
        The frozen plant at each sample of the flight.
    controllers : mapping or sequence of mappings ``{channel: DiscretePid}``
        The controllers in use at each sample (one mapping: the same at every sample, e.g. the
        gains of one condition frozen for the whole flight). Every sample must use the same
        actuators.
    Ts : float
        Sample time [s] (the PIDs').
    times : array_like
        The samples' times [s], strictly increasing.
    spec : LoopSpecification, optional
        What each frozen loop must meet (:attr:`AlongFlight.meets`).
    stride, nodes :
        Which samples are analysed (:func:`analysis_indices`; ``nodes`` e.g. from
        :func:`node_indices`). The scheduling rate is at every sample.
    n_grid : int
        Frequencies of the grid (``1e-4`` rad/s to ``pi/Ts``, log-spaced).

    Returns
    -------
    AlongFlight
    """
    Ts = check_positive("Ts", Ts)
    plants = list(plants)
    n = len(plants)
    if n == 0 or not all(isinstance(p, RollPlant) for p in plants):
        raise InputError("plants", "must be a non-empty sequence of RollPlant")
    if isinstance(controllers, Mapping):
        ctls: Sequence[Mapping[str, DiscretePid]] = [controllers] * n
    else:
        ctls = list(controllers)
        if len(ctls) != n:
            raise InputError("controllers", f"must be one mapping or {n} (one per plant)",
                             len(ctls))
    if spec is not None and not isinstance(spec, LoopSpecification):
        raise InputError("spec", "must be a LoopSpecification or None", type(spec).__name__)
    rate = scheduling_rate(plants, times)
    idx = analysis_indices(n, stride, nodes)
    w = frequency_grid(Ts, W_MIN, n_grid)
    rows = []
    chans: tuple[str, ...] | None = None
    cache: dict[Any, dict[str, Any]] = {}
    for k in idx:
        cy = _controller_coefficients(ctls[k], Ts)
        if chans is None:
            chans = tuple(cy)
        elif tuple(cy) != chans:
            raise InputError(f"controllers[{int(k)}]", f"must use the actuators {list(chans)} "
                             "like the first sample's", list(cy))
        key = (plants[k], tuple(ctls[k].items()))
        if key not in cache:  # a frozen stretch of the flight: one analysis
            cache = {key: _one(plants[k], cy, Ts, w, spec)}
        rows.append(cache[key])
    assert chans is not None
    breaks = ("sensor", *chans) if len(chans) == 2 else ("sensor",)
    res = {name: np.array([r[name] for r in rows]) for name in rows[0]}
    wc = res["wc"]
    prate = rate.plant_rate(wc, chans, idx)
    with np.errstate(all="ignore"):
        ratio = np.where(np.isfinite(wc) & (wc > 0), prate / wc, math.inf)
    return AlongFlight(
        t=rate.t[idx], index=idx, channels=chans, breaks=breaks, stable=res["stable"],
        ms=res["ms"], mt=res["mt"], wc=wc, gm_db={b: res[f"gm_{b}"] for b in breaks},
        pm_deg={b: res[f"pm_{b}"] for b in breaks},
        disk={b: res[f"disk_{b}"] for b in breaks}, noise=res["noise"], rate=rate,
        plant_rate=prate, ratio=ratio, spec=spec, meets=_meets(spec, res, breaks))
