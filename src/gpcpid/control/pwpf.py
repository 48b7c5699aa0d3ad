"""Pulse-width pulse-frequency (PWPF) modulator of the on/off cold-gas thruster.

A real cold-gas thruster is a solenoid valve: closed, or fully open in one direction (force
``+F_max`` or ``-F_max``, i.e. the valve command ``+limit`` or ``-limit`` through the force
gain). The PWPF modulator turns the autopilot's continuous valve command ``u`` (degrees, the
command the continuous valve would receive) into such pulses. In normalised units
``c = u / limit`` and output ``o in {-1, 0, +1}`` (valve command ``o * limit``):

* a first-order lag on the error between command and output (the *prefilter*)::

      Tm f' = Km (c - o) - f

* a Schmitt trigger on ``f``: a closed valve opens in direction ``sign(f)`` when
  ``|f| >= Uon``; an open valve (direction ``o``) closes when ``o f <= Uoff``, but not
  before it has been open for the valve's minimum on-time ``min_on``;
* a command at or beyond the valve's full opening (``|c| >= 1``: the autopilot's command is
  saturated) holds the valve open in that direction (the modulator's pulses are for the
  linear range; a saturated demand is full thrust, as for the continuous valve at its limit).

Sampling (exact at the modulator's own samples): the modulator runs at ``dt = Ts / substeps``
(the control rate or an integer multiple of it); the command is held over each control
interval and the output over each modulator interval, so the lag is discretised exactly,
``f[j+1] = a f[j] + (1 - a) Km (c[j] - o[j])`` with ``a = exp(-dt / Tm)``. The trigger looks
at ``f`` at the modulator's samples; when it finds a threshold crossed since the previous
sample it switches and the lag restarts from the threshold it crossed (in the continuous
modulator ``f`` equals the threshold at every switch). So every on and off phase of the
sampled modulator is the continuous one rounded up to the modulator's grid: for a constant
command ``T <= T_sampled < T + dt`` (checked against :func:`static_characteristic` by a test).

Static characteristic (constant input ``C`` in ``(Uon/Km, 1)``; Krøvel 2005, eq. for the
on/off times of the PWPF modulator; with ``h = Uon - Uoff``)::

    T_on  = -Tm ln(1 - h / (Uon - Km (C - 1)))
    T_off = -Tm ln(1 - h / (Km C - Uoff))
    duty  = T_on / (T_on + T_off),   frequency = 1 / (T_on + T_off)

Below the dead zone ``C <= Uon/Km`` the valve never opens (after the first transient); the
valve stays open for ``C >= 1`` (saturated command).

Defaults ``Km = 4.5, Tm = 0.85 s, Uon = 0.45, Uoff = 0.15`` (thresholds relative to the full
opening) are the example settings of T. D. Krøvel, *Optimal Tuning of PWPF Modulator for
Attitude Control*, MSc thesis, NTNU, 2005 (and "Optimal selection of PWPF parameters"),
inside the ranges recommended there (``2 < Km < 7``, ``0.1 < Tm < 1``, ``Uon > 0.3``,
``Uoff < 0.8 Uon``); B. Wie, *Space Vehicle Dynamics and Control* (AIAA, 2nd ed. 2008), sec.
7.3, describes the same modulator. The minimum on-time default (10 ms) is a typical small
cold-gas valve's minimum impulse bit (a choice, not from those sources); ``substeps = 10``
runs the modulator at 10x the control rate (1 ms switching resolution at ``Ts = 0.01``).

Design with the modulator (how its static gain is accounted for): the autopilot is designed for
the continuous valve (unit gain from command to valve opening) and run with the modulator
unchanged. Above its dead zone the modulator's mean output ``duty`` rises with slope close to
1 in ``C`` (:meth:`PwpfSettings.describe` gives the least-squares slope over the linear range,
1.007 for the defaults) and lies below ``C`` by roughly the dead zone ``Uon/Km``: so the loop
keeps the small-signal gain it was designed for, and the offset is a dead zone that the PID's
integral removes on average, leaving the limit cycle (``limit_cycle_deg``). No gain
compensation is applied.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

import numba as nb
import numpy as np

from gpcpid.defaults import MAX_PWPF_MIN_ON
from gpcpid.errors import InputError, check_int_range, check_nonneg, check_positive

__all__ = [
    "PW_LEN",
    "THRUSTER_MODELS",
    "PwpfSettings",
    "modulate",
    "parse_pwpf",
    "pwpf_sample",
    "static_characteristic",
]

THRUSTER_MODELS = ("continuous", "pwpf")

# kernel parameter vector (float64), one per run; on == 0: continuous valve
_PW_ON, _PW_A, _PW_B, _PW_KM, _PW_UON, _PW_UOFF, _PW_NMIN, _PW_N, _PW_L, _PW_DT = range(10)
PW_LEN = 10
MAX_SUBSTEPS = 1000


@dataclass(frozen=True)
class PwpfSettings:
    """Settings of the PWPF modulator (see the module docstring).

    Parameters
    ----------
    km : float
        Prefilter gain ``Km`` (> 0).
    tm : float
        Prefilter time constant ``Tm`` [s] (> 0).
    u_on, u_off : float
        Schmitt-trigger thresholds relative to the full opening, ``0 <= u_off < u_on < km``.
    min_on : float
        Minimum on-time of the valve [s] (rounded up to the modulator's grid; at least one
        modulator sample).
    substeps : int
        Modulator samples per control sample (1 = control rate).
    """

    km: float = 4.5
    tm: float = 0.85
    u_on: float = 0.45
    u_off: float = 0.15
    min_on: float = 0.01
    substeps: int = 10

    def __post_init__(self) -> None:
        check_positive("pwpf.km", self.km)
        check_positive("pwpf.tm", self.tm)
        check_nonneg("pwpf.u_off", self.u_off)
        check_positive("pwpf.u_on", self.u_on)
        if not self.u_off < self.u_on:
            raise InputError("pwpf.u_off", "must be < u_on (hysteresis of the trigger)",
                             self.u_off)
        if not self.u_on < self.km:
            raise InputError("pwpf.u_on", "must be < km (else the valve fires only when the "
                             "command is saturated)", self.u_on)
        if check_nonneg("pwpf.min_on", self.min_on) > MAX_PWPF_MIN_ON:
            raise InputError("pwpf.min_on", f"must be a number of seconds in [0, "
                             f"{MAX_PWPF_MIN_ON:g}] (and at most the run's duration)",
                             self.min_on)
        n = check_int_range("pwpf.substeps", self.substeps, 1, MAX_SUBSTEPS)
        for name in ("km", "tm", "u_on", "u_off", "min_on"):
            object.__setattr__(self, name, float(getattr(self, name)))
        object.__setattr__(self, "substeps", n)

    @property
    def hysteresis(self) -> float:
        """``h = Uon - Uoff``."""
        return self.u_on - self.u_off

    @property
    def dead_zone(self) -> float:
        """``Uon / Km``: relative commands at or below it never open the valve in steady
        state."""
        return self.u_on / self.km

    def dt(self, Ts: float) -> float:
        """The modulator's sample time ``Ts / substeps`` [s]."""
        return check_positive("Ts", Ts) / self.substeps

    def min_on_samples(self, Ts: float) -> int:
        """Minimum on-time in modulator samples: ``ceil(min_on / dt)``, at least 1."""
        return max(1, math.ceil(self.min_on / self.dt(Ts) - 1e-9))

    def params(self, Ts: float, limit: float) -> np.ndarray:
        """The kernel's parameter vector for a valve of full opening ``limit`` [deg]."""
        if not (isinstance(limit, (int, float, np.floating)) and math.isfinite(limit)
                and limit > 0):
            raise InputError("thruster.limit", "must be finite and > 0 for the on/off valve "
                             "(its full opening)", limit)
        lim = float(limit)
        dt = self.dt(Ts)
        p = np.zeros(PW_LEN)
        a = math.exp(-dt / self.tm)
        p[_PW_ON] = 1.0
        p[_PW_A] = a
        p[_PW_B] = -math.expm1(-dt / self.tm)
        p[_PW_KM] = self.km
        p[_PW_UON] = self.u_on
        p[_PW_UOFF] = self.u_off
        p[_PW_NMIN] = self.min_on_samples(Ts)
        p[_PW_N] = self.substeps
        p[_PW_L] = lim
        p[_PW_DT] = dt
        return p

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    def describe(self, Ts: float) -> dict[str, Any]:
        """Settings plus derived figures: modulator sample time, minimum on-time in samples,
        dead zone, the minimum pulse width of the continuous modulator at its dead zone
        ``-Tm ln(1 - h/Km)``, the highest pulse frequency of its static characteristic and the
        least-squares slope of the mean output ``duty(C)`` over the linear range (the
        modulator's static gain as the loop sees it; see the module docstring)."""
        dz = self.dead_zone
        c = np.linspace(dz + 0.02 * (1 - dz), 1 - 0.02 * (1 - dz), 200) if dz < 1 else None
        slope = freq = math.nan
        if c is not None:
            sc = static_characteristic(c, self)
            slope = float(np.polyfit(c, sc["duty"], 1)[0])
            freq = float(np.nanmax(sc["frequency"]))
        d = self.to_dict()
        d.update({"dt": self.dt(Ts), "min_on_samples": self.min_on_samples(Ts),
                  "dead_zone": dz, "min_pulse_s": -self.tm * math.log1p(-self.hysteresis
                                                                         / self.km),
                  "max_frequency_hz": freq, "static_gain": slope,
                  "source": "Krovel 2005 (PWPF static characteristic and default settings)"})
        return d


_KEYS = ("km", "tm", "u_on", "u_off", "min_on", "substeps")


def parse_pwpf(text: str | None, field: str = "--pwpf") -> PwpfSettings:
    """``"km=4.5,tm=0.85,u_on=0.45,u_off=0.15,min_on=0.01,substeps=10"`` (any subset, the rest
    default) -> :class:`PwpfSettings`; raises :class:`InputError` naming ``field``."""
    if text is None or not str(text).strip():
        return PwpfSettings()
    allowed = f"must be KEY=VALUE[,KEY=VALUE...] with keys among {list(_KEYS)}"
    kw: dict[str, Any] = {}
    for part in str(text).split(","):
        key, sep, val = part.strip().partition("=")
        key = key.strip()
        if not sep or key not in _KEYS or key in kw:
            raise InputError(field, allowed, text)
        try:
            kw[key] = int(val) if key == "substeps" else float(val)
        except ValueError:
            raise InputError(field, allowed, text) from None
    try:
        return PwpfSettings(**kw)
    except InputError as err:
        raise InputError(f"{field} {err.field.removeprefix('pwpf.')}", err.allowed,
                         err.got) from None


@nb.njit(cache=True, error_model="numpy", inline="always")
def pwpf_sample(c: float, f: float, fp: float, o: float, non: int, a: float, b: float,
                km: float, uon: float, uoff: float, nmin: int
                ) -> tuple[float, float, float, int, int]:
    """One modulator sample at ``t_j`` on scalars (the single implementation, used by the
    simulator kernel and :func:`modulate`).

    ``c``: normalised command held over ``[t_j, t_j + dt)``; ``f``: lag state at ``t_j``;
    ``fp``: lag state the previous sample looked at; ``o``: output over the previous interval
    (-1, 0 or 1); ``non``: modulator intervals the current pulse has lasted; ``a, b``:
    ``exp(-dt/Tm)`` and ``1 - a``; ``nmin``: minimum on-time in samples.

    Returns ``(o', f_j, f_{j+1}, non', ended)``: the output over ``[t_j, t_j + dt)``, the lag
    state the trigger used (restarted at the threshold on a switch, see the module docstring),
    the next lag state, the updated pulse length and the length of the pulse that ended at
    ``t_j`` (0 if none).
    """
    on = o
    if o == 0.0:
        if c >= 1.0:
            on = 1.0
        elif c <= -1.0:
            on = -1.0
        elif f >= uon:
            on = 1.0
            if fp < uon:
                f = uon
        elif f <= -uon:
            on = -1.0
            if fp > -uon:
                f = -uon
    elif non >= nmin:
        oc = o * c
        if oc >= 1.0:
            pass
        elif oc <= -1.0:
            on = -o
        elif o * f <= uoff:
            on = 0.0
            if o * fp > uoff:
                f = o * uoff
    ended = 0
    if on != o:
        if o != 0.0:
            ended = non
        non = 0
    if on != 0.0:
        non += 1
    fn = a * f + b * (km * (c - on))
    return on, f, fn, non, ended


@nb.njit(cache=True, error_model="numpy")
def _modulate(c: np.ndarray, a: float, b: float, km: float, uon: float, uoff: float,
              nmin: int, out: np.ndarray) -> None:
    f = 0.0
    fp = 0.0
    o = 0.0
    non = 0
    for j in range(c.shape[0]):
        o, fu, fn, non, _ = pwpf_sample(c[j], f, fp, o, non, a, b, km, uon, uoff, nmin)
        out[j] = o
        fp = fu
        f = fn


def modulate(command: Any, settings: PwpfSettings | None = None, *, dt: float,
             limit: float = 1.0) -> np.ndarray:
    """Run the modulator alone on a command sampled at its own rate ``dt`` (the value at
    ``j`` held over ``[j dt, (j+1) dt)``), from rest. Returns the valve commands
    ``o[j] * limit`` (``o`` in -1, 0, 1); ``command`` is in the units of ``limit``. The
    simulator runs the same :func:`pwpf_sample`."""
    s = settings or PwpfSettings()
    dt = check_positive("dt", dt)
    lim = check_positive("limit", limit)
    c = np.ascontiguousarray(np.asarray(command, dtype=float).ravel()) / lim
    if not np.all(np.isfinite(c)):
        raise InputError("command", "must be finite")
    nmin = max(1, math.ceil(s.min_on / dt - 1e-9))
    out = np.empty(c.size)
    _modulate(c, math.exp(-dt / s.tm), -math.expm1(-dt / s.tm), s.km, s.u_on, s.u_off, nmin,
              out)
    return out * lim


def static_characteristic(c: Any, settings: PwpfSettings | None = None) -> dict[str, Any]:
    """The continuous modulator's response to a constant relative command ``c`` (Krøvel 2005;
    formulas in the module docstring), elementwise for ``|c| < 1``: ``t_on``, ``t_off``
    [s], ``duty`` (signed, fraction of the time open), ``frequency`` [Hz]. Inside the dead
    zone (``|c| <= Uon/Km``) ``t_on = nan``, ``t_off = inf``, ``duty = frequency = 0``; at
    ``|c| >= 1`` the valve is held open: ``duty = sign(c)``, ``frequency = 0``. The minimum
    on-time is not part of the formula."""
    s = settings or PwpfSettings()
    c = np.asarray(c, dtype=float)
    C = np.abs(c)
    h = s.hysteresis
    with np.errstate(divide="ignore", invalid="ignore"):
        lin = (s.dead_zone < C) & (C < 1.0)
        t_on = np.where(lin, -s.tm * np.log1p(-h / (s.u_on - s.km * (C - 1.0))), np.nan)
        t_off = np.where(lin, -s.tm * np.log1p(-h / (s.km * C - s.u_off)), np.inf)
        per = t_on + t_off
        duty = np.where(lin, t_on / per, np.where(C >= 1.0, 1.0, 0.0)) * np.sign(c)
        freq = np.where(lin, 1.0 / per, 0.0)
    return {"t_on": t_on, "t_off": t_off, "duty": duty, "frequency": freq}
