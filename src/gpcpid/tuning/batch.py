"""A standard test batch of process models and a fair comparison of the tuning methods on it.

The plants are the families of the AMIGO test batch (K. J. Åström, T. Hägglund, "Revisiting the
Ziegler-Nichols step response method for PID control", *J. Process Control* 14 (2004)
635-650, sec. 3; *Advanced PID Control*, ISA, 2006, sec. 7.2), a subset of their parameter
values chosen here to cover lag-dominant, balanced and delay-dominant first- and second-order
lags, higher-order lags, integrating and non-minimum-phase plants::

    P1  e^{-s}/(1 + sT)                        P2  e^{-s}/(1 + sT)^2
    P4  1/(s + 1)^n                            P5  1/((1 + s)(1 + a s)(1 + a^2 s)(1 + a^3 s))
    P6  e^{-L1 s}/(s (1 + s T1))               P7  T/((1 + sT)(1 + sT1)) e^{-L1 s}, T1 + L1 = 1
    P8  (1 - a s)/(s + 1)^3                    P9  1/((s + 1)((sT)^2 + 1.4 sT + 1))

Every method (:func:`gpcpid.tuning.tune.tune`) is judged on the same loop: the full-order
plant with its exact delay under ZOH at ``Ts``, controller ``u = Cr r - Cy y`` (P and I on the
error, D on the measurement). :func:`loop_response` simulates it exactly at the samples
(:func:`gpcpid.lti.zoh.delayed_ss`: the ZOH plant with its delay as a shift register is exact
for inputs held between samples, as a controller's output and a step are):

* load: a unit step at the plant input at ``t = 0``, set point 0; ``load_iae = Ts sum |e_k|``
  (the sampled error; ``1/ki`` is its integral ``IE`` for a loop without overshoot);
* set point: a unit step, no load; ``overshoot`` [%] of the peak above 1 and ``settling``,
  the first time after which ``|y - 1| <= 2 %`` stays true.

The run lasts until the slowest closed-loop mode has decayed by ``1e-6`` (from the spectral
radius), at most :data:`MAX_SAMPLES` samples.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from gpcpid.defaults import DEFAULT_MS
from gpcpid.errors import InputError
from gpcpid.lti.expr import parse_tf
from gpcpid.lti.zoh import delayed_ss
from gpcpid.tuning.tune import tune

__all__ = [
    "BATCH",
    "MAX_SAMPLES",
    "BatchPlant",
    "LoopResponse",
    "compare_tuners",
    "criterion",
    "loop_response",
    "markdown_table",
]

MAX_SAMPLES = 40000


@dataclass(frozen=True)
class BatchPlant:
    """One plant of the batch: ``expr`` (a rational function of s) with ``delay`` [s], tuned
    at ``Ts`` [s]; ``family`` is the class it stands for."""

    name: str
    family: str
    expr: str
    delay: float
    Ts: float = 0.05


BATCH: tuple[BatchPlant, ...] = (
    BatchPlant("P1 T=10", "lag-dominant", "1/(1+10*s)", 1.0),
    BatchPlant("P1 T=3", "lag-dominant", "1/(1+3*s)", 1.0),
    BatchPlant("P2 T=10", "lag-dominant", "1/(1+10*s)^2", 1.0),
    BatchPlant("P1 T=1", "balanced", "1/(1+s)", 1.0),
    BatchPlant("P2 T=1", "balanced", "1/(1+s)^2", 1.0),
    BatchPlant("P1 T=0.3", "delay-dominant", "1/(1+0.3*s)", 1.0),
    BatchPlant("P1 T=0.1", "delay-dominant", "1/(1+0.1*s)", 1.0),
    BatchPlant("P2 T=0.1", "delay-dominant", "1/(1+0.1*s)^2", 1.0),
    BatchPlant("P4 n=3", "higher-order", "1/(s+1)^3", 0.0),
    BatchPlant("P4 n=4", "higher-order", "1/(s+1)^4", 0.0),
    BatchPlant("P4 n=8", "higher-order", "1/(s+1)^8", 0.0, 0.1),
    BatchPlant("P5 a=0.2", "higher-order", "1/((1+s)*(1+0.2*s)*(1+0.04*s)*(1+0.008*s))", 0.0,
               0.01),
    BatchPlant("P5 a=0.5", "higher-order", "1/((1+s)*(1+0.5*s)*(1+0.25*s)*(1+0.125*s))", 0.0,
               0.02),
    BatchPlant("P7 T=10 T1=0.5", "higher-order", "10/((1+10*s)*(1+0.5*s))", 0.5),
    BatchPlant("P9 T=0.5", "higher-order", "1/((s+1)*(0.25*s^2+0.7*s+1))", 0.0, 0.02),
    BatchPlant("P6 T1=0.1", "integrating", "1/(s*(1+0.1*s))", 1.0),
    BatchPlant("P6 T1=1", "integrating", "1/(s*(1+s))", 1.0),
    BatchPlant("P6 L1=0.3 T1=1", "integrating", "1/(s*(1+s))", 0.3, 0.02),
    BatchPlant("P8 a=0.2", "non-minimum-phase", "(1-0.2*s)/(s+1)^3", 0.0),
    BatchPlant("P8 a=0.5", "non-minimum-phase", "(1-0.5*s)/(s+1)^3", 0.0),
    BatchPlant("P8 a=1", "non-minimum-phase", "(1-s)/(s+1)^3", 0.0),
)

METHODS = ("gpc", "zn", "simc", "amigo", "migo")


@dataclass(frozen=True)
class LoopResponse:
    """Closed-loop metrics of :func:`loop_response` (``nan`` when the loop is unstable)."""

    stable: bool
    load_iae: float
    overshoot: float
    settling: float
    final: float
    horizon: float


def _observable(num_r: np.ndarray, num_y: np.ndarray, den: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """State space of ``u = (Nr r - Ny y)/Den`` (observable canonical form, monic ``den``)."""
    n = len(den) - 1
    nr = np.concatenate([np.zeros(n + 1 - len(num_r)), num_r])
    ny = np.concatenate([np.zeros(n + 1 - len(num_y)), num_y])
    A = np.zeros((n, n))
    A[:, 0] = -den[1:]
    A[:-1, 1:] = np.eye(n - 1)
    B = np.column_stack([nr[1:] - nr[0] * den[1:], -(ny[1:] - ny[0] * den[1:])])
    C = np.zeros((1, n))
    C[0, 0] = 1.0
    D = np.array([[nr[0], -ny[0]]])
    return A, B, C, D


def loop_response(num: Sequence[float], den: Sequence[float], delay: float, Ts: float,
                  controller: dict[str, Any]) -> LoopResponse:
    """Load and set-point responses of the sampled loop (module docstring).

    ``controller`` is the ``"controller"`` entry of :func:`gpcpid.tuning.tune.tune`
    (``r_to_u`` and ``y_to_u`` numerators and denominators in powers of z, same denominator).
    """
    import control  # heavy: python-control, for the state-space realisation

    G = control.ss(control.tf(list(num), list(den)))
    P = delayed_ss(G.A, G.B, G.C, G.D, Ts, delay)
    Ap, Bp, Cp = (np.asarray(x, dtype=float) for x in (P.A, P.B, P.C))
    if np.any(np.asarray(P.D) != 0):
        raise InputError("tf", "the sampled plant must be strictly proper")
    dr = np.asarray(controller["r_to_u"]["den"], dtype=float)
    dy = np.asarray(controller["y_to_u"]["den"], dtype=float)
    if not np.allclose(dr, dy):
        raise InputError("controller", "r_to_u and y_to_u must share their denominator")
    Ac, Bc, Cc, Dc = _observable(np.asarray(controller["r_to_u"]["num"], dtype=float),
                                 np.asarray(controller["y_to_u"]["num"], dtype=float),
                                 dy / dy[0])
    n, nc = Ap.shape[0], Ac.shape[0]
    # x+ = A x + B [r, d];  y = Cp xp;  u = Cc xc + Dr r - Dy y
    A = np.zeros((n + nc, n + nc))
    A[:n, :n] = Ap + Bp @ (Dc[:, 1:2] @ Cp)
    A[:n, n:] = Bp @ Cc
    A[n:, :n] = Bc[:, 1:2] @ Cp
    A[n:, n:] = Ac
    B = np.zeros((n + nc, 2))
    B[:n, 0:1] = Bp * Dc[0, 0]
    B[:n, 1:2] = Bp
    B[n:, 0:1] = Bc[:, 0:1]
    C = np.concatenate([Cp[0], np.zeros(nc)])
    rho = float(np.max(np.abs(np.linalg.eigvals(A))))
    if not rho < 1.0:
        nan = math.nan
        return LoopResponse(False, nan, nan, nan, nan, nan)
    N = MAX_SAMPLES if rho >= 1.0 - 1e-12 else int(min(MAX_SAMPLES, max(
        400, math.ceil(math.log(1e-6) / math.log(rho)))))
    X = np.zeros((n + nc, 2))  # column 0: set-point step, column 1: load step
    U = np.array([[1.0, 0.0], [0.0, 1.0]])  # r, d for each experiment
    BU = B @ U
    y = np.empty((N, 2))
    for k in range(N):
        y[k] = C @ X
        X = A @ X + BU
    e_sp = 1.0 - y[:, 0]
    e_ld = -y[:, 1]
    out = np.nonzero(np.abs(e_sp) > 0.02)[0]
    settling = 0.0 if out.size == 0 else (out[-1] + 1) * Ts
    if out.size and out[-1] == N - 1:
        settling = math.inf
    return LoopResponse(True, float(Ts * np.sum(np.abs(e_ld))),
                        float(max(0.0, (np.max(y[:, 0]) - 1.0) * 100.0)), float(settling),
                        float(y[-1, 0]), float(N * Ts))


def compare_tuners(plants: Sequence[BatchPlant] = BATCH, *, ms: float = DEFAULT_MS,
              methods: Sequence[str] = METHODS) -> list[dict[str, Any]]:
    """Tune every plant with every method (defaults, ``ms`` the gpc/MIGO target) and measure
    the loops. One row per (plant, method): ``plant``, ``family``, ``method``, ``stable``,
    ``ms``, ``ki``, ``ki_ratio_migo``, ``load_iae``, ``overshoot``, ``settling``, ``kp``,
    ``kd``, ``error`` (the one-line reason when a method refuses the plant)."""
    rows: list[dict[str, Any]] = []
    for pl in plants:
        num, den = parse_tf(pl.expr)
        for meth in methods:
            row: dict[str, Any] = {"plant": pl.name, "family": pl.family, "method": meth}
            try:
                res = tune(pl.expr, delay=pl.delay, Ts=pl.Ts, method=meth, ms=ms)
            except InputError as err:
                row.update(error=str(err), stable=None)
                rows.append(row)
                continue
            lr = loop_response(num, den, pl.delay, pl.Ts, res["controller"])
            tu = res["tuning"]
            row.update(stable=lr.stable and bool(res["margins"]["stable"]), ms=tu["ms"],
                       ki=tu["ki"], kp=res["gains"]["kp"], kd=res["gains"]["kd"],
                       ki_ratio_migo=res["ki_ratio_migo"], load_iae=lr.load_iae,
                       overshoot=lr.overshoot, settling=lr.settling, final=lr.final,
                       error=None)
            rows.append(row)
    return rows


def criterion(rows: Sequence[dict[str, Any]], *, simc_ms_max: float = 1.75
              ) -> dict[str, Any]:
    """The issue's load criterion: over the plants where SIMC's own ``Ms <= simc_ms_max``
    and both loops are stable, the median of ``load_iae(gpc) / load_iae(simc)``."""
    by = {(r["plant"], r["method"]): r for r in rows}
    ratios = {}
    for (plant, meth), r in by.items():
        if meth != "simc" or not r.get("stable") or not r["ms"] <= simc_ms_max:
            continue
        g = by.get((plant, "gpc"))
        if g is None or not g.get("stable"):
            ratios[plant] = math.inf
            continue
        ratios[plant] = g["load_iae"] / r["load_iae"]
    med = statistics.median(ratios.values()) if ratios else math.nan
    return {"plants": sorted(ratios), "ratios": ratios, "median_ratio": med,
            "holds": bool(med <= 1.25)}


def _f(x: Any, fmt: str = ".3g") -> str:
    if x is None:
        return "-"
    if isinstance(x, bool):
        return "yes" if x else "**no**"
    if isinstance(x, float):
        if math.isnan(x):
            return "-"
        if math.isinf(x):
            return "inf"
        return format(x, fmt)
    return str(x)


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The comparison as a markdown table (one line per plant and method)."""
    head = ("| plant | family | method | stable | Ms | ki | ki/ki_MIGO | load IAE | "
            "overshoot % | settling s |")
    lines = [head, "|" + "---|" * 10]
    for r in rows:
        if r.get("error"):
            lines.append(f"| {r['plant']} | {r['family']} | {r['method']} | refused: "
                         f"{r['error']} | | | | | | |")
            continue
        lines.append(f"| {r['plant']} | {r['family']} | {r['method']} | {_f(r['stable'])} | "
                     f"{_f(r['ms'])} | {_f(r['ki'])} | {_f(r['ki_ratio_migo'], '.2f')} | "
                     f"{_f(r['load_iae'])} | {_f(r['overshoot'], '.1f')} | "
                     f"{_f(r['settling'], '.3g')} |")
    return "\n".join(lines)
