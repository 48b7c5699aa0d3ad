"""One rigid body (roll angle and rate) driven by two actuators and read by one sensor.

Equations (paper eq. 5-13; units: degrees and seconds throughout)::

    phi'' = -A2 phi' + A1 delta_a + KA3 F + M_dis
    delta_a = w1^2/(s^2 + 2 eta1 w1 s + w1^2) e^{-Td1 s} u1      (fin servo)
    F       = w2^2/(s^2 + 2 eta2 w2 s + w2^2) e^{-Td2 s} u2      (thruster valve)
    phi_m   = k wn^2/(s^2 + 2 xi wn s + wn^2) phi                (sensor)

``KA3`` is the paper's ``K*A3`` (force gain times arm over inertia). Both actuators act on
the same rigid body: the simulator keeps one body state, never two summed plants.

Examples
--------
>>> p = condition("high")
>>> p.A1, p.A2, p.KA3
(0.02, 0.1, 0.35)
>>> G, L = p.channel("fin")
>>> round(L, 3)
0.01
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from gpcpid.errors import InputError, check_finite, check_nonneg, check_positive
from gpcpid.lti.convert import series

__all__ = [
    "ACTUATOR_SETS",
    "CHANNELS",
    "CONDITIONS",
    "Actuator",
    "RollPlant",
    "Sensor",
    "condition",
    "from_physical",
    "preset_name",
]

CHANNELS = ("fin", "thruster")
"""The actuator channels of the roll plant, in the order of the kernel's command vector."""
ACTUATOR_SETS = {"both": ("fin", "thruster"), "fin": ("fin",), "thruster": ("thruster",)}
"""The actuator sets an autopilot can use (``--actuators``): name -> channels in use."""


@dataclass(frozen=True)
class Actuator:
    """Second-order actuator ``w^2/(s^2 + 2 eta w s + w^2) e^{-delay s}`` with an output limit
    (``limit`` in the actuator's units, degrees)."""

    w: float
    eta: float
    delay: float
    limit: float = math.inf
    name: str = "actuator"

    def __post_init__(self) -> None:
        check_positive(f"{self.name}.w", self.w)
        eta = check_finite(f"{self.name}.eta", self.eta)
        if eta <= 0:
            raise InputError(f"{self.name}.eta", "damping must be > 0", self.eta)
        check_nonneg(f"{self.name}.delay", self.delay)
        if math.isnan(self.limit) or self.limit <= 0:
            raise InputError(f"{self.name}.limit", "must be > 0 (inf for none)", self.limit)

    @property
    def num(self) -> np.ndarray:
        return np.array([self.w**2])

    @property
    def den(self) -> np.ndarray:
        return np.array([1.0, 2 * self.eta * self.w, self.w**2])


@dataclass(frozen=True)
class Sensor:
    """Second-order sensor ``k wn^2/(s^2 + 2 xi wn s + wn^2)`` (Table 1)."""

    k: float = 1.0
    wn: float = 2 * math.pi * 100
    xi: float = 0.7

    def __post_init__(self) -> None:
        k = check_finite("sensor.k", self.k)
        if k == 0:
            raise InputError("sensor.k", "must be non-zero", self.k)
        check_positive("sensor.wn", self.wn)
        if check_finite("sensor.xi", self.xi) <= 0:
            raise InputError("sensor.xi", "damping must be > 0", self.xi)

    @property
    def num(self) -> np.ndarray:
        return np.array([self.k * self.wn**2])

    @property
    def den(self) -> np.ndarray:
        return np.array([1.0, 2 * self.xi * self.wn, self.wn**2])


def _fin() -> Actuator:
    return Actuator(w=60.0, eta=0.6, delay=0.01, limit=10.0, name="fin")


def _thruster() -> Actuator:
    return Actuator(w=70.0, eta=0.75, delay=0.01, limit=3.0, name="thruster")


@dataclass(frozen=True)
class RollPlant:
    """The MISO roll channel: ``A1`` (fin effectiveness), ``A2`` (roll damping, > 0 is stable),
    ``KA3`` (thruster effectiveness), two actuators and a sensor.

    Variants are made with :func:`dataclasses.replace` (or :meth:`replace`)."""

    A1: float
    A2: float
    KA3: float
    fin: Actuator = field(default_factory=_fin)
    thruster: Actuator = field(default_factory=_thruster)
    sensor: Sensor = field(default_factory=Sensor)
    name: str = "custom"

    def __post_init__(self) -> None:
        check_finite("A1", self.A1)
        check_finite("A2", self.A2)
        check_finite("KA3", self.KA3)
        if self.A1 == 0 and self.KA3 == 0:
            raise InputError("A1/KA3", "at least one actuator must have non-zero effectiveness")

    def replace(self, **changes: object) -> RollPlant:
        return dataclasses.replace(self, **changes)

    def actuator(self, ch: str) -> Actuator:
        if ch not in CHANNELS:
            raise InputError("channel", f"must be one of {list(CHANNELS)}", ch)
        return self.fin if ch == "fin" else self.thruster

    def effectiveness(self, ch: str) -> float:
        self.actuator(ch)
        return self.A1 if ch == "fin" else self.KA3

    def rigid_body_tf(self, ch: str):
        """``gain/(s (s + A2))`` for channel ``ch`` (python-control, continuous)."""
        import control  # heavy: python-control, only for its transfer-function objects

        return control.tf([self.effectiveness(ch)], [1.0, self.A2, 0.0])

    def channel_coeffs(self, ch: str) -> tuple[np.ndarray, np.ndarray, float]:
        """Full-order channel ``actuator x rigid body x sensor`` as ``(num, den, delay)``:
        continuous coefficients (descending powers of s, without the delay) and the transport
        delay [s]; the coefficients of :meth:`channel`'s transfer function, without importing
        python-control."""
        act = self.actuator(ch)
        num, den = series((act.num, act.den),
                          (np.array([self.effectiveness(ch)]), np.array([1.0, self.A2, 0.0])),
                          (self.sensor.num, self.sensor.den))
        return num, den, float(act.delay)

    def channel(self, ch: str):
        """Full-order channel ``actuator x rigid body x sensor`` as a continuous python-control
        transfer function (without the delay) and its transport delay [s] (see
        :meth:`channel_coeffs`)."""
        import control  # heavy: python-control, only for its transfer-function objects

        num, den, delay = self.channel_coeffs(ch)
        return control.tf(num, den), delay

    def state_space(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Continuous full-order model, 8 states.

        States ``[phi, phi', delta_a, delta_a', F, F', phi_m, phi_m']``; inputs
        ``[u1 (fin, before its delay), u2 (thruster, before its delay), M_dis]``; outputs
        ``[phi_m (sensor reading), phi]``. Returns ``(A, B, C, D)``; the input delays are
        ``(fin.delay, thruster.delay, 0)``.
        """
        f, t, sn = self.fin, self.thruster, self.sensor
        A = np.zeros((8, 8))
        A[0, 1] = 1.0
        A[1, 1] = -self.A2
        A[1, 2] = self.A1
        A[1, 4] = self.KA3
        A[2, 3] = 1.0
        A[3, 2] = -f.w**2
        A[3, 3] = -2 * f.eta * f.w
        A[4, 5] = 1.0
        A[5, 4] = -t.w**2
        A[5, 5] = -2 * t.eta * t.w
        A[6, 7] = 1.0
        A[7, 6] = -sn.wn**2
        A[7, 7] = -2 * sn.xi * sn.wn
        A[7, 0] = sn.k * sn.wn**2
        B = np.zeros((8, 3))
        B[3, 0] = f.w**2
        B[5, 1] = t.w**2
        B[1, 2] = 1.0
        C = np.zeros((2, 8))
        C[0, 6] = 1.0
        C[1, 0] = 1.0
        D = np.zeros((2, 3))
        return A, B, C, D

    @property
    def input_delays(self) -> tuple[float, float, float]:
        return (self.fin.delay, self.thruster.delay, 0.0)

    def to_dict(self) -> dict[str, float]:
        return {"A1": float(self.A1), "A2": float(self.A2), "KA3": float(self.KA3)}


CONDITIONS: dict[str, tuple[float, float, float]] = {
    # name: (A1, A2, KA3), paper eq. 26-28
    "high": (0.02, 0.1, 0.35),
    "middle": (1.0, 0.1, 0.35),
    "low": (20.0, 1.0, 0.35),
}


def condition(name: str) -> RollPlant:
    """Preset flight condition ``"high"``, ``"middle"`` or ``"low"`` (paper eq. 26-28)."""
    if not isinstance(name, str) or name not in CONDITIONS:
        raise InputError("condition", f"must be one of {list(CONDITIONS)}", name)
    A1, A2, KA3 = CONDITIONS[name]
    return RollPlant(A1=A1, A2=A2, KA3=KA3, name=name)


def preset_name(plant: RollPlant) -> str:
    """The paper condition whose defaults (manual weights, the comparisons that go by the
    name) apply to ``plant``: its name when it is that condition's plant, else ``"custom"``
    (a vehicle's point named ``high`` but another plant must not be taken for the paper's)."""
    return plant.name if plant.name in CONDITIONS and plant == condition(plant.name) \
        else "custom"


def from_physical(*, qbar: float, S: float, d: float, V: float, Ixx: float,
                  Cl_omega: float, Cl_delta_a: float, arm: float, force_gain: float,
                  **kw: object) -> RollPlant:
    """Build the plant from physical parameters (paper eq. 2-3, 9); every parameter is required.

    Parameters (SI units; the derivatives are dimensionless, per radian)
    ----------
    qbar : dynamic pressure [Pa] (>= 0)
    S : reference area [m^2]
    d : reference length (diameter) [m]
    V : airspeed [m/s]
    Ixx : roll inertia [kg m^2]
    Cl_omega : roll damping derivative [1/rad] w.r.t. the reduced roll rate ``p d / (2 V)``
        (``Cl_omega < 0`` gives damping ``A2 > 0``)
    Cl_delta_a : roll moment derivative of the fin deflection [1/rad]
    arm : thruster moment arm [m]
    force_gain : thruster force per unit valve command [N]
    kw : further :class:`RollPlant` fields (``fin``, ``thruster``, ``sensor``, ``name``)

    ``A1 = qbar S d Cl_delta_a / Ixx`` [1/s^2], ``A2 = -qbar S d^2 Cl_omega / (2 V Ixx)``
    [1/s], ``KA3 = force_gain * arm / Ixx``. As in the paper's eq. 9 the coefficients are
    used with the roll angle and the fin deflection in the same unit (degrees in gpcpid), so
    the per-radian derivatives enter unchanged (docs/vehicle.md).

    >>> p = from_physical(qbar=1e3, S=0.05, d=0.25, V=300, Ixx=10, Cl_omega=-2.0,
    ...                   Cl_delta_a=0.004, arm=0.35, force_gain=10.0)
    >>> round(p.A1, 4), round(p.A2, 6), round(p.KA3, 3)
    (0.005, 0.001042, 0.35)
    """
    vals = {}
    for k_, v in {"qbar": qbar, "S": S, "d": d, "V": V, "Ixx": Ixx, "arm": arm}.items():
        vals[k_] = check_positive(k_, v) if k_ != "qbar" else check_nonneg(k_, v)
    Clw = check_finite("Cl_omega", Cl_omega)
    Cld = check_finite("Cl_delta_a", Cl_delta_a)
    fg = check_finite("force_gain", force_gain)
    A2 = -vals["qbar"] * vals["S"] * vals["d"] ** 2 * Clw / (2 * vals["V"] * vals["Ixx"])
    A1 = vals["qbar"] * vals["S"] * vals["d"] * Cld / vals["Ixx"]
    KA3 = fg * vals["arm"] / vals["Ixx"]
    return RollPlant(A1=A1, A2=A2, KA3=KA3, **kw)  # type: ignore[arg-type]
