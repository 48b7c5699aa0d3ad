"""Every controller the package can build, by name, behind one interface.

:func:`build` returns a :class:`Built`: what :func:`gpcpid.sim.simulate.simulate` runs
(``runnable``: PIDs or a state-space controller, run by the numba kernel) or, for the MPC,
the :class:`~gpcpid.controllers.mpc.Mpc` (run through a per-sample Python callback,
:mod:`gpcpid.sim.pyloop`), its linear loop controller from ``[r, y]`` to
``[u_fin, u_thruster]`` (``linear``; for the MPC the unconstrained law, i.e. the full-order GPC)
and its JSON. Names (:data:`CONTROLLERS`):

``gpc-pid-joint``        the GPC-PID autopilot exactly as ``gpcpid simulate --condition C``
                         builds and runs it (its scenario defaults; automatic weights, one
                         cost over both actuators, shared integral on the fin)
``gpc-pid-independent``  automatic weights with two SISO GPC designs summed and separate
                         integrals (``allocation="independent"``), horizons ``(30, 6)``
``incremental``          incremental GPC (:mod:`.incremental`)
``full-gpc``             full-order GPC with a steady-state Kalman filter (:mod:`.full_gpc`)
``mpc``                  constrained MPC, OSQP (:mod:`.mpc`)
``zn``                   Ziegler–Nichols ultimate-gain PID on each actuator's channel
``simc``                 Skogestad's SIMC PID on each reduced channel
``amigo``                Åström–Hägglund AMIGO step-response PID on each channel

The PID baselines run with the actuators' limits and back-calculation anti-windup, like the
GPC-PID. The controllers other than ``gpc-pid-joint`` see the raw reference (no reference
model); ``gpc-pid-joint`` sees whatever ``gpcpid simulate`` gives it (``sim_kwargs``).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.control.feedforward import reference_plan
from gpcpid.control.pid import DiscretePid, PidGains, loop_controller
from gpcpid.control.statespace import StateSpaceController
from gpcpid.controllers.full_gpc import design_full_gpc
from gpcpid.controllers.incremental import design_incremental
from gpcpid.controllers.linear import analyse
from gpcpid.controllers.mpc import Mpc
from gpcpid.defaults import DEFAULT_TS
from gpcpid.errors import InputError
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.lti.reduction import reduce
from gpcpid.plant import ACTUATOR_SETS
from gpcpid.plant.roll import RollPlant
from gpcpid.tuning.amigo import amigo_gains
from gpcpid.tuning.simc import simc_reduced
from gpcpid.tuning.ziegler_nichols import zn_gains

__all__ = ["CONTROLLERS", "LABELS", "Built", "build", "parse_controllers"]

CONTROLLERS = ("gpc-pid-joint", "gpc-pid-independent", "incremental", "full-gpc", "mpc", "zn",
               "simc", "amigo")
LABELS = {"gpc-pid-joint": "GPC-PID joint", "gpc-pid-independent": "GPC-PID independent",
          "incremental": "incremental GPC", "full-gpc": "full-order GPC", "mpc": "MPC (OSQP)",
          "zn": "ZN-PID", "simc": "SIMC-PID", "amigo": "AMIGO-PID"}


@dataclass(frozen=True, eq=False)
class Built:
    """One built controller (module docstring)."""

    name: str
    runnable: Any
    linear: StateSpaceController
    design: dict[str, Any]
    mpc: Any = None
    pids: dict[str, DiscretePid] = field(default_factory=dict)
    sim_kwargs: dict[str, Any] = field(default_factory=dict)

    @property
    def label(self) -> str:
        return LABELS.get(self.name, self.name)

    @property
    def kernel(self) -> bool:
        """Runs in the numba kernel (everything but the MPC)."""
        return self.mpc is None


def parse_controllers(text: str | None) -> list[str]:
    """``"a,b"`` -> names (all when None); unknown names are an :class:`InputError`."""
    if text is None:
        return list(CONTROLLERS)
    names = [t.strip() for t in str(text).split(",") if t.strip()]
    if not names:
        raise InputError("--controllers", f"comma-separated names among {list(CONTROLLERS)}",
                         text)
    for n in names:
        if n not in CONTROLLERS:
            raise InputError("--controllers", f"names must be among {list(CONTROLLERS)}", n)
    if len(set(names)) != len(names):
        raise InputError("--controllers", "each name at most once", text)
    return names


def _pid_linear(pids: dict[str, DiscretePid], Ts: float) -> StateSpaceController:
    A, B, C, D = loop_controller({ch: (p.gains, p.post, p.derivative_on, p.setpoint_weight)
                                  for ch, p in pids.items()}, Ts)
    return StateSpaceController(Ts, A, B, C, D, channels=tuple(pids), name="pid")


def _baseline(plant: RollPlant, method: str, Ts: float, channels: tuple[str, ...]
              ) -> tuple[dict[str, DiscretePid], dict[str, Any]]:

    pids: dict[str, DiscretePid] = {}
    info: dict[str, Any] = {}
    for ch in channels:
        G, L = plant.channel(ch)
        if method == "zn":

            z = zn_gains(G, L, "pid", tf=0.01, field=f"{ch} channel")
            g = z.gains
            info[ch] = {"ku": z.ultimate.ku, "tu": z.ultimate.tu, **g.to_dict()}
        elif method == "simc":

            red = reduce(np.asarray(G.num[0][0]), np.asarray(G.den[0][0]), L)
            s = simc_reduced(red, tf=0.01)
            g = s.gains
            info[ch] = g.to_dict()
        else:

            a = amigo_gains(np.asarray(G.num[0][0]), np.asarray(G.den[0][0]), L, kind="pid",
                            tf=0.01)
            g = a.gains
            info[ch] = {"kc": a.kc, "ti": a.ti, "td": a.td, **g.to_dict()}
        lim = plant.actuator(ch).limit
        pids[ch] = DiscretePid(PidGains(g.kp, g.ki, g.kd, g.tf), Ts, u_min=-lim, u_max=lim)
    return pids, info


def build(name: str, plant: RollPlant, *, Ts: float = DEFAULT_TS, actuators: str = "both",
          p: int = 30, m: int = 6, noise_var: float = 0.09,
          cache: dict[str, Any] | None = None) -> Built:
    """Build controller ``name`` for ``plant`` (module docstring). ``p, m``: the GPC-PID's
    horizons (``gpcpid simulate``'s defaults); ``noise_var``: the sensor-noise variance the
    full-order GPC's Kalman filter and weight search assume; ``cache``: a dict shared by
    calls for one plant (the MPC reuses the full-order GPC's design)."""

    if name not in CONTROLLERS:
        raise InputError("controller", f"must be one of {list(CONTROLLERS)}", name)
    chans = tuple(ACTUATOR_SETS[actuators])
    if name == "gpc-pid-joint" and plant.name in ("high", "middle", "low"):
        # exactly what `gpcpid simulate --condition C` runs (scenario defaults)
        from gpcpid.scenarios.schema import Scenario, build_simulation

        built = build_simulation(Scenario().with_overrides(**{
            "plant.condition": plant.name, "design.actuators": actuators, "design.Ts": Ts}))
        d = built["design"]
        runnable = built["controllers"]  # whatever `gpcpid simulate` hands to simulate()
        pids = dict(runnable) if isinstance(runnable, dict) else d.pids()
        extra = {k: v for k, v in built["kwargs"].items() if k == "reference_model"}
        A, B, C, D = d.loop_controller()
        lin = StateSpaceController(Ts, A, B, C, D, channels=tuple(d.channels), name="pid")
        return Built(name, runnable, lin, d.to_dict(), pids=pids, sim_kwargs=extra)
    if name in ("gpc-pid-joint", "gpc-pid-independent"):

        kw: dict[str, Any] = {}
        if name == "gpc-pid-independent" and len(chans) == 2:
            kw = {"allocation": "independent", "integral": "separate"}
        d = design_autopilot(plant, actuators, p=p, m=m, Ts=Ts, **kw)
        pids = {ch: cd.pid() for ch, cd in d.channels.items()}
        A, B, C, D = d.loop_controller()
        lin = StateSpaceController(Ts, A, B, C, D, channels=tuple(d.channels), name="pid")
        # the joint autopilot runs as gpcpid simulate runs it (its reference model, as for the
        # preset conditions above); the independent pair sees the raw reference, like the
        # other baselines
        rm = reference_plan(d.reference_model, d.feedforward) if name == "gpc-pid-joint" \
            else False
        return Built(name, pids, lin, d.to_dict(), pids=pids, sim_kwargs={"reference_model": rm})
    if name in ("zn", "simc", "amigo"):
        pids, info = _baseline(plant, name, Ts, chans)
        lin = _pid_linear(pids, Ts)
        A, B, C, D = lin.loop_ss()
        return Built(name, pids, lin, {"controller": name, "channels": info,
                                       "loop": {"controller": _ss_json(lin)}}, pids=pids)
    if name == "incremental":

        g = design_incremental(plant, actuators, Ts=Ts, reference_model=None)
        ss = g.state_space_controller()
        return Built(name, ss, ss, _design_json(name, plant, ss, g.to_info()))

    key = f"full-gpc:{actuators}:{Ts}:{noise_var}"
    g = None if cache is None else cache.get(key)
    if g is None:
        g = design_full_gpc(plant, actuators, Ts=Ts, noise_var=noise_var,
                            reference_model=None)
        if cache is not None:
            cache[key] = g
    ss = g.state_space_controller()
    if name == "full-gpc":
        return Built(name, ss, ss, _design_json(name, plant, ss, g.to_info()))

    mpc = Mpc(g)
    js = _design_json(name, plant, ss, g.to_info())
    js["mpc"] = {k: v for k, v in mpc.to_dict().items() if k != "unconstrained"}
    return Built(name, ss, ss, js, mpc=mpc)


def _ss_json(ss: StateSpaceController) -> dict[str, Any]:
    return {"Ts": float(ss.Ts), "inputs": ["r", "y"], "outputs": ["u_fin", "u_thruster"],
            "A": ss.A.tolist(), "B": ss.B.tolist(), "C": ss.C.tolist(), "D": ss.D.tolist()}


def _design_json(name: str, plant: RollPlant, ss: StateSpaceController,
                 info: dict[str, Any]) -> dict[str, Any]:
    """The ``gpcpid design --controller`` JSON of a state-space controller: its matrices
    under ``"controller"`` (``r_to_u``/``y_to_u`` the columns of ``B``/``D``), weights, and
    the loop analysis with ``"loop": {"controller": ...}``."""

    a = analyse(ss, plant)
    ctl = ss.to_dict()
    ctl["r_to_u"] = {"B": ss.B[:, 0].tolist(), "D": ss.D[:, 0].tolist()}
    ctl["y_to_u"] = {"B": ss.B[:, 1].tolist(), "D": ss.D[:, 1].tolist()}
    return {"condition": plant.name, "Ts": float(ss.Ts), "controller_kind": name,
            "plant": plant.to_dict(), "controller": ctl, "weights": info,
            "loop": {"margins": a.margins["loop"], "margins_at": {
                ch: a.margins[ch] for ch in ss.channels}, "spectral_radius": a.rho,
                "stable": a.stable, "ms": a.ms, "mt": a.mt, "controller": _ss_json(ss)}}
