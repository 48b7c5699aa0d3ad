"""``gpcpid simulate``: the closed roll loop of a scenario (exact sampled-data), written to
DIR (:mod:`gpcpid.scenarios.runner`: ``trace.csv``, ``metrics.json``, ``design.json``,
``roll.png``).

``--controller gpc-pid`` (the default) simulates the scenario's GPC-PID; ``incremental``,
``full-gpc`` or ``mpc`` simulates the scenario with that controller (:mod:`gpcpid.compare.
registry`): the same outputs, the same ``trace.csv`` columns, ``u_fin``/``u_thruster`` the
commands applied after saturation; the MPC through its per-sample Python loop, continuous valve
only.
"""

from __future__ import annotations

from typing import Any

import click
import numpy as np

from gpcpid.cli.options import CONTROLLER, HORIZONS_SEARCHED, vehicle_options
from gpcpid.cli.root import guarded, warn
from gpcpid.cli.thruster_flags import SCENARIO_FLAGS, thruster_options, thruster_overrides
from gpcpid.cli.validate import (
    check_controller,
    check_horizons,
    check_simulate,
    flag_names,
    resolve_vehicle,
    unread_flags_line,
)
from gpcpid.defaults import MAX_FULL_ORDER_STATES, PAPER_HORIZONS
from gpcpid.errors import InputError
from gpcpid.files.outputs import locked_out, staged_dir
from gpcpid.resources import check_full_order_size

# (the scenarios (pydantic), the design and the simulator (numba) are imported inside the
# functions, so that gpcpid --help stays fast)

__all__ = ["simulate_cmd", "vehicle_overrides"]

# scenario key -> the flag that sets it
_SIM_FLAGS = {"plant.condition": "--condition", "design.actuators": "--actuators",
              "design.p": "--p", "design.m": "--m", "simulation.duration": "--duration",
              "simulation.reference": "--reference", "simulation.noise_var": "--noise",
              "simulation.seed": "--seed", "simulation.limits": "--no-limits",
              **SCENARIO_FLAGS}


def _flag_error(err: Any, given: dict[str, Any]) -> Any:
    """Name the command-line flag in an error about a value that came from that flag (else
    the scenario key)."""
    field = getattr(err, "field", "")
    if field in ("reference", "duration", "noise_var", "seed"):  # simulate()'s own names
        field = f"simulation.{field}"
    if field in _SIM_FLAGS and given.get(field) is not None:
        return InputError(_SIM_FLAGS[field], err.allowed, err.got)
    if field != getattr(err, "field", ""):
        return InputError(field, err.allowed, err.got)
    return err


def _scenario(scenario: str | None) -> Any:
    from gpcpid.scenarios.schema import Scenario, load_scenario

    return load_scenario(scenario) if scenario else Scenario()


@click.command("simulate")
@click.argument("scenario", required=False, type=str)
@click.option("--condition", type=str, default=None,
              help="Flight condition: high, middle or low [scenario or high].")
@click.option("--actuators", type=str, default=None, help="both, fin or thruster [both].")
@click.option("--p", "p", type=int, default=None,
              help=f"Prediction horizon [scenario, else with automatic weights chosen among "
                   f"{HORIZONS_SEARCHED}; manual: {PAPER_HORIZONS[0]}].")
@click.option("--m", "m", type=int, default=None,
              help=f"Control horizon [scenario, else chosen with p; manual: "
                   f"{PAPER_HORIZONS[1]}].")
@click.option("--duration", type=float, default=None, help="Simulated time [s] [200].")
@click.option("--reference", type=str, default=None,
              help="step:AMP[:T0], ramp:SLOPE[:T0], square:AMP:PERIOD[:T0] or csv:PATH "
                   "[step:20]. csv:PATH: a CSV file whose header row names the columns 't' "
                   "(time [s], strictly increasing) and 'reference' (roll [deg], finite); "
                   "other columns are ignored; linear interpolation at the samples, constant "
                   "before the first and after the last row.")
@click.option("--no-limits", "no_limits", is_flag=True, default=False,
              help="Remove every saturation and rate limit (linear loop).")
@click.option("--noise", "noise", type=float, default=None,
              help="Variance [deg^2] of the Gaussian measurement noise [0].")
@click.option("--disturbance", is_flag=True, default=False,
              help="The paper's input disturbances: 1 deg on the fin input and 0.3 deg on the "
                   "thruster input at t = 100 s.")
@click.option("--seed", type=int, default=None, help="Noise seed [0].")
@click.option("--out", "out", type=str, required=True,
              help="Output directory (trace.csv, metrics.json, design.json, roll.png).")
@thruster_options()
@vehicle_options
@CONTROLLER
@guarded
def simulate_cmd(scenario: str | None, condition: str | None, actuators: str | None,
                 p: int | None, m: int | None, duration: float | None, reference: str | None,
                 no_limits: bool, noise: float | None, disturbance: bool, seed: int | None,
                 out: str, thruster: str | None = None, km: float | None = None,
                 tm: float | None = None, u_on: float | None = None, u_off: float | None = None,
                 min_on: float | None = None, substeps: int | None = None,
                 controller: str | None = None, vehicle: str | None = None,
                 point: str | None = None, qbar: float | None = None,
                 speed: float | None = None, altitude: float | None = None) -> None:
    """Simulate the closed roll loop (exact sampled-data, both actuators) and write DIR.

    trace.csv columns: t, reference, roll, roll_rate, roll_measured, u_fin, u_thruster,
    act_fin, act_thruster (u_thruster_command with the on/off valve), d_fin, d_thruster,
    m_dis, error (reference - roll) and reference_seen (the reference the controllers see:
    the reference model's trajectory when the design has one).

    --vehicle FILE --point NAME (or --qbar/--speed): the vehicle's plant, actuators, sensor,
    Ts, command rate limits and (unless --noise) its sensor noise replace the scenario's
    [plant] (docs/vehicle.md).
    """
    kind = check_controller(controller)
    _res, veh, _rec = resolve_vehicle(
        {"vehicle": vehicle, "point": point, "qbar": qbar, "speed": speed,
         "altitude": altitude, "condition": condition},
        {"condition"} if condition is not None else set(), noise_key=None)
    vplant = _res.get("plant")
    pw = {"km": km, "tm": tm, "u_on": u_on, "u_off": u_off, "min_on": min_on,
          "substeps": substeps}
    check_horizons(p, m)  # the GPC-PID's checks, whichever controller runs
    if kind != "gpc-pid":
        unread = unread_flags_line(kind, {"p": p, "m": m})
        with flag_names({"out": "--out"}):
            _simulate_controller(kind, scenario, condition=condition, actuators=actuators,
                                 duration=duration, reference=reference, no_limits=no_limits,
                                 noise=noise, disturbance=disturbance, seed=seed, out=out,
                                 thruster=thruster, unread=unread, vehicle=(veh, vplant),
                                 **pw)
        return
    with flag_names({"out": "--out"}), locked_out(out, "simulate"):
        _simulate_gpc_pid(scenario, condition=condition, actuators=actuators, p=p, m=m,
                          duration=duration, reference=reference, no_limits=no_limits,
                          noise=noise, disturbance=disturbance, seed=seed, out=out,
                          thruster=thruster, vehicle=(veh, vplant), **pw)


def vehicle_overrides(veh: Any, plant: Any, sc: Any, noise: float | None) -> dict[str, Any]:
    """The scenario overrides of ``--vehicle`` (``veh``) at its ``plant``: the coefficients,
    actuators and sensor of ``[plant]``, the vehicle's ``Ts`` (a scenario that sets another
    ``design.Ts`` is refused), its sensor noise unless ``--noise`` and its rate limits."""
    from gpcpid.plant import CONDITIONS

    if veh is None:
        return {}
    if "Ts" in sc.design.model_fields_set and sc.design.Ts != veh.Ts:
        raise InputError("design.Ts", f"the vehicle file sets Ts = {veh.Ts:g}; drop design.Ts "
                         "from the scenario or edit the vehicle file", sc.design.Ts)
    over: dict[str, Any] = {"plant.A1": plant.A1, "plant.A2": plant.A2, "plant.KA3": plant.KA3,
                            "design.Ts": veh.Ts,
                            "simulation.noise_var": veh.sensor_noise if noise is None
                            else noise}
    if plant.name in CONDITIONS:  # the name of the design (manual weights' defaults)
        over["plant.condition"] = plant.name
    for part in ("fin", "thruster"):
        a = getattr(plant, part)
        over.update({f"plant.{part}.{k}": getattr(a, k) for k in ("w", "eta", "delay",
                                                                   "limit")})
    over.update({f"plant.sensor.{k}": getattr(plant.sensor, k) for k in ("k", "wn", "xi")})
    over.update({f"controller.rate_limit_{ch}": r for ch, r in veh.rate_limits.items()})
    return over


def _simulate_gpc_pid(scenario: str | None, *, condition: str | None, actuators: str | None,
                      p: int | None, m: int | None, duration: float | None,
                      reference: str | None, no_limits: bool, noise: float | None,
                      disturbance: bool, seed: int | None, out: str, thruster: str | None,
                      vehicle: tuple[Any, Any] = (None, None), **pw: Any) -> None:
    from gpcpid.scenarios.runner import write_scenario_outputs

    sc = _scenario(scenario)
    over: dict[str, Any] = {"plant.condition": condition, "design.actuators": actuators,
                            "design.p": p, "design.m": m, "simulation.duration": duration,
                            "simulation.reference": reference, "simulation.noise_var": noise,
                            "simulation.seed": seed}
    over.update(thruster_overrides(thruster, **pw))
    if no_limits:
        over["simulation.limits"] = False
    if disturbance:
        over.update({"disturbance.paper": True, "disturbance.fin": 0.0,
                     "disturbance.thruster": 0.0, "disturbance.moment": 0.0})
    try:
        over.update(vehicle_overrides(*vehicle, sc, noise))
        sc = sc.with_overrides(**over)
        check_simulate(sc, out, over)  # sizes, disk, --out rule: before any work
        notes = _no_effect(sc, disturbance)
        met = write_scenario_outputs(sc, out)
    except InputError as err:
        raise _flag_error(err, over) from None
    for field, why in notes:  # after the run: an error stays the one line on stderr
        warn(field, why)
    div = " DIVERGED" if met["diverged"] else ""
    click.echo(f"gpcpid simulate: wrote {out}/{{trace.csv,metrics.json,design.json,roll.png}}"
               f"  IAE={met['iae']:.6g}  overshoot={met['overshoot']:.4g}%{div}"
               + (f"  firings={met['thruster_firings']:.0f}"
                  f" on-time={met['thruster_on_time_s']:.4g}s"
                  if met.get("thruster_firings") == met.get("thruster_firings") else ""))


def _no_effect(sc: Any, disturbance_flag: bool) -> list[tuple[str, str]]:
    """``(field, why)`` per setting that cannot act on this run (a disturbance after its
    end, a metric window longer than the run): the warnings printed once the run is done."""
    from gpcpid.scenarios.schema import scenario_warnings

    why = scenario_warnings(sc)
    notes = []
    dist = [k for k in why if k.startswith("disturbance.")]
    if disturbance_flag and dist:  # the paper's steps, both at 100 s: one line for the flag
        notes.append(("--disturbance", why[dist[0]].replace(
            f"the {dist[0][12:-6]} disturbance", "the paper's disturbance")))
    notes += [(k, v) for k, v in why.items()
              if not (disturbance_flag and k.startswith("disturbance."))]
    return notes


def _simulate_controller(kind: str, scenario: str | None, *, condition: str | None,
                         actuators: str | None, duration: float | None, reference: str | None,
                         no_limits: bool, noise: float | None, disturbance: bool,
                         seed: int | None, out: str, thruster: str | None,
                         unread: str | None = None, vehicle: tuple[Any, Any] = (None, None),
                         **pw: Any) -> None:
    """``gpcpid simulate --controller KIND`` for a controller other than the GPC-PID."""
    from gpcpid.scenarios.schema import design_plant

    sc = _scenario(scenario)
    over: dict[str, Any] = {"plant.condition": condition, "design.actuators": actuators,
                            "simulation.duration": duration, "simulation.reference": reference,
                            "simulation.noise_var": noise, "simulation.seed": seed}
    if no_limits:
        over["simulation.limits"] = False
    if disturbance:
        over.update({"disturbance.paper": True, "disturbance.fin": 0.0,
                     "disturbance.thruster": 0.0, "disturbance.moment": 0.0})
    over.update(thruster_overrides(thruster, **pw))
    try:
        over.update(vehicle_overrides(*vehicle, sc, noise))
        sc = sc.with_overrides(**over)
        check_simulate(sc, out, over)  # sizes, samples, disk, --out rule: before any work
        if kind in ("full-gpc", "mpc"):
            check_full_order_size(design_plant(sc), sc.design.actuators, sc.design.Ts,
                                  "design.Ts", MAX_FULL_ORDER_STATES)
        if kind == "mpc" and sc.thruster.model == "pwpf":
            raise InputError("--thruster", "the MPC runs with the continuous valve only")
    except InputError as err:
        raise _flag_error(err, over) from None
    if unread:
        click.echo(unread, err=True)
    with locked_out(out, "simulate"):
        _run_controller(kind, sc, out, disturbance)


def _run_controller(kind: str, sc: Any, out: str, disturbance: bool = False) -> None:
    """Build ``--controller KIND`` for the scenario, simulate it and write ``out`` (locked);
    ``disturbance``: the paper's disturbance came from ``--disturbance`` (its warning)."""
    from gpcpid.compare.registry import build
    from gpcpid.files.tables import json_dumps, to_csv
    from gpcpid.plotting import plot_result
    from gpcpid.scenarios.schema import build_simulation
    from gpcpid.sim.metrics import unavailable_metrics
    from gpcpid.sim.pyloop import simulate_mpc
    from gpcpid.sim.simulate import simulate

    notes = _no_effect(sc, disturbance)
    built = build_simulation(sc)
    skw = built["kwargs"]
    nv = float(skw.get("noise_var", 0.0))
    b = build(kind, built["design_plant"], Ts=sc.design.Ts, actuators=sc.design.actuators,
              noise_var=nv if nv > 0 else 0.09)
    with staged_dir(out, "simulate", "--out") as tmp:
        if b.mpc is None:
            res = simulate(built["plant"], b.runnable, record=True, **skw)
            met = res.metrics.run(0)
        else:
            r, run = simulate_mpc(b.mpc, built["plant"], duration=skw["duration"],
                                  reference=skw["reference"],
                                  disturbances=skw["disturbances"],
                                  noise_var=skw["noise_var"], seed=skw["seed"],
                                  limits=skw["limits"], reference_model=None,
                                  metric_options=skw["metric_options"],
                                  divergence_bound=skw["divergence_bound"])
            res = _TraceResult(r)
            met = dict(r.metrics)
            met["qp_calls"] = run.osqp_calls
        info = {"metrics": met,
                "unavailable": unavailable_metrics(skw["metric_options"], int(res.t.size),
                                                   sc.design.Ts),
                "run": {"controller": kind, "condition": sc.plant.condition,
                        "duration": skw["duration"], "reference": skw["reference"].spec,
                        "noise_var": skw["noise_var"], "seed": skw["seed"],
                        "limits": skw["limits"]}}
        to_csv(res, tmp / "trace.csv")
        (tmp / "metrics.json").write_text(json_dumps(info) + "\n")
        (tmp / "design.json").write_text(json_dumps(b.design) + "\n")
        plot_result(res, 0, tmp / "roll.png", title=f"{kind}, {sc.plant.condition} altitude")
    for field, why in notes:
        warn(field, why)
    div = " DIVERGED" if met.get("diverged") else ""
    click.echo(f"gpcpid simulate --controller {kind}: wrote "
               f"{out}/{{trace.csv,metrics.json,design.json,roll.png}}  IAE={met['iae']:.6g}  "
               f"overshoot={met['overshoot']:.4g}%{div}")


class _TraceResult:
    """A :class:`gpcpid.sim.pyloop.CallbackResult` seen as a one-run simulation result
    (for :func:`gpcpid.files.tables.to_csv` and the plot)."""

    def __init__(self, r: Any) -> None:
        from gpcpid.sim.layout import SIGNALS

        self.t = r.t
        self.traces = r.traces[None]
        self.signals = SIGNALS
        self.batch = 1
        tr = r.traces
        self.inputs = r.inputs if r.inputs is not None else np.zeros((r.t.size, 3))
        self.reference_seen = r.reference_seen
        self.thruster_command = None
        self.noise_var = np.array([1.0 if np.any(tr[:, 3] != tr[:, 1]) else 0.0])
        self.controllers = ({"fin": None, "thruster": None},)
        self.metrics = type("M", (), {"diverged": np.array([bool(r.metrics.get("diverged"))]),
                                      "divergence_time": np.array([np.nan])})()
