"""The command-line side of the controllers beyond the PID: ``--controller`` on ``gpcpid
design`` and ``gpcpid simulate``, and ``gpcpid compare``.

``--controller`` is added to the existing commands without changing them (:func:`extend`):
``gpc-pid`` (the default) runs the command as before; ``incremental``, ``full-gpc`` or
``mpc`` designs that controller for the condition (:mod:`gpcpid.compare.registry`) and
prints its JSON (``design``) or simulates the scenario with it (``simulate``: the same
outputs, ``trace.csv`` columns unchanged, ``u_fin``/``u_thruster`` the commands applied after
saturation; the MPC through its per-sample Python loop, continuous valve only).
"""

from __future__ import annotations

import functools
import sys
from collections.abc import Callable
from typing import Any

import click

from gpcpid.errors import InputError

__all__ = ["DESIGN_CONTROLLERS", "compare_command", "extend"]

DESIGN_CONTROLLERS = ("gpc-pid", "incremental", "full-gpc", "mpc")


def _check_kind(kind: str | None) -> str:
    k = "gpc-pid" if kind is None else kind
    if k not in DESIGN_CONTROLLERS:
        raise InputError("--controller", f"must be one of {list(DESIGN_CONTROLLERS)}", kind)
    return k


def _option() -> click.Option:
    return click.Option(["--controller", "controller"], type=str, default=None,
                        help="gpc-pid (default), incremental, full-gpc or mpc "
                             "(docs/controllers.md).")


def _design(kind: str, kw: dict[str, Any]) -> None:
    from gpcpid.compare.registry import build
    from gpcpid.files.jsonio import dumps
    from gpcpid.gpc.channel import ACTUATOR_SETS
    from gpcpid.plant import condition as make_condition

    try:
        plant = make_condition(kw.get("condition") or "high")
    except InputError as err:
        raise InputError("--condition", err.allowed, err.got) from None
    act = kw.get("actuators") or "both"
    if act not in ACTUATOR_SETS:
        raise InputError("--actuators", f"must be one of {list(ACTUATOR_SETS)}", act)
    b = build(kind, plant, Ts=kw.get("ts") or 0.01, actuators=act)
    d = b.design
    if kw.get("as_json"):
        click.echo(dumps(d))
        return
    lp = d["loop"]
    mg = lp["margins"]
    click.echo(f"gpcpid design --controller {kind}: condition={d['condition']} Ts={d['Ts']} "
               f"order={d['controller']['order']}  Ms={lp['ms']:.4g}  GM={mg['gain_db']} dB  "
               f"PM={mg['phase_deg']} deg  spectral radius={lp['spectral_radius']:.9f} "
               f"({'stable' if lp['stable'] else 'UNSTABLE'})  (--json for the matrices)")


def _simulate(kind: str, kw: dict[str, Any]) -> None:
    from gpcpid.compare.registry import build
    from gpcpid.files.outputs import check_out, staged_dir
    from gpcpid.files.tables import json_dumps
    from gpcpid.scenarios.schema import Scenario, build_simulation, load_scenario
    from gpcpid.sim.pyloop import simulate_mpc
    from gpcpid.sim.simulate import simulate

    sc = load_scenario(kw["scenario"]) if kw.get("scenario") else Scenario()
    over: dict[str, Any] = {"plant.condition": kw.get("condition"),
                            "design.actuators": kw.get("actuators"),
                            "simulation.duration": kw.get("duration"),
                            "simulation.reference": kw.get("reference"),
                            "simulation.noise_var": kw.get("noise"),
                            "simulation.seed": kw.get("seed")}
    if kw.get("no_limits"):
        over["simulation.limits"] = False
    if kw.get("disturbance"):
        over.update({"disturbance.paper": True, "disturbance.fin": 0.0,
                     "disturbance.thruster": 0.0, "disturbance.moment": 0.0})
    from gpcpid.cli.thruster_flags import thruster_overrides

    over.update(thruster_overrides(kw.get("thruster"), km=kw.get("km"), tm=kw.get("tm"),
                                   u_on=kw.get("u_on"), u_off=kw.get("u_off"),
                                   min_on=kw.get("min_on"), substeps=kw.get("substeps")))
    sc = sc.with_overrides(**over)
    out = kw["out"]
    check_out(out, "simulate", "--out")
    built = build_simulation(sc)
    skw = built["kwargs"]
    if kind == "mpc" and skw.get("thruster") == "pwpf":
        raise InputError("--thruster", "the MPC runs with the continuous valve only")
    noise = float(skw.get("noise_var", 0.0))
    b = build(kind, built["design_plant"], Ts=sc.design.Ts, actuators=sc.design.actuators,
              noise_var=noise if noise > 0 else 0.09)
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
        info = {"metrics": met, "run": {"controller": kind, "condition": sc.plant.condition,
                                        "duration": skw["duration"],
                                        "reference": skw["reference"].spec,
                                        "noise_var": skw["noise_var"], "seed": skw["seed"],
                                        "limits": skw["limits"]}}
        from gpcpid.files.tables import to_csv

        to_csv(res, tmp / "trace.csv")
        (tmp / "metrics.json").write_text(json_dumps(info) + "\n")
        (tmp / "design.json").write_text(json_dumps(b.design) + "\n")
        from gpcpid.plotting import plot_result

        plot_result(res, 0, tmp / "roll.png", title=f"{kind}, {sc.plant.condition} altitude")
    div = " DIVERGED" if met.get("diverged") else ""
    click.echo(f"gpcpid simulate --controller {kind}: wrote "
               f"{out}/{{trace.csv,metrics.json,design.json,roll.png}}  IAE={met['iae']:.6g}  "
               f"overshoot={met['overshoot']:.4g}%{div}")


class _TraceResult:
    """A :class:`gpcpid.sim.pyloop.CallbackResult` seen as a one-run simulation result
    (for :func:`gpcpid.files.tables.to_csv` and the plot)."""

    def __init__(self, r: Any) -> None:
        import numpy as np

        from gpcpid.sim.kernel import SIGNALS

        self.t = r.t
        self.traces = r.traces[None]
        self.signals = SIGNALS
        self.batch = 1
        tr = r.traces
        self.inputs = r.inputs if r.inputs is not None else np.zeros((r.t.size, 3))
        self.thruster_command = None
        self.noise_var = np.array([1.0 if np.any(tr[:, 3] != tr[:, 1]) else 0.0])
        self.controllers = ({"fin": None, "thruster": None},)
        self.metrics = type("M", (), {"diverged": np.array([bool(r.metrics.get("diverged"))]),
                                      "divergence_time": np.array([np.nan])})()


def _wrap(cmd: click.Command, kind_fn: Callable[[str, dict[str, Any]], None],
          guarded: Callable[..., Any]) -> None:
    orig = cmd.callback
    assert orig is not None

    @functools.wraps(orig)
    def callback(*args: Any, controller: str | None = None, **kw: Any) -> Any:
        @guarded
        def run() -> Any:
            k = _check_kind(controller)
            if k == "gpc-pid":
                return orig(*args, **kw)
            return kind_fn(k, kw)

        return run()

    cmd.callback = callback
    cmd.params.append(_option())


def compare_command(guarded: Callable[..., Any]) -> click.Command:
    """The ``gpcpid compare`` command (:mod:`gpcpid.compare`)."""

    @click.command("compare")
    @click.option("--out", "out", type=str, required=True,
                  help="Output directory (compare.csv, compare.md, compare.html, figures).")
    @click.option("--controllers", type=str, default=None,
                  help="Comma-separated subset of gpc-pid-joint, gpc-pid-independent, "
                       "incremental, full-gpc, mpc, zn, simc, amigo [all].")
    @click.option("--thruster", type=str, default="continuous", show_default=True,
                  help="continuous or pwpf (on/off valve with the PWPF modulator).")
    @click.option("--condition", type=str, default="high", show_default=True,
                  help="Flight condition: high, middle or low.")
    @click.option("--runs", type=int, default=1000, show_default=True,
                  help="Monte Carlo runs (A1, A2 dispersed by +-30 %).")
    @click.option("--duration", type=float, default=200.0, show_default=True,
                  help="Length of every run [s].")
    @click.option("--quiet", is_flag=True, help="No progress on stderr.")
    @guarded
    def compare_cmd(out: str, controllers: str | None, thruster: str, condition: str,
                    runs: int, duration: float, quiet: bool) -> None:
        """Every controller on one scenario set: step, disturbance, noise, +-30 % on A1/A2,
        Monte Carlo; writes DIR (docs/controllers.md)."""
        from gpcpid.compare import CompareOptions, run_compare
        from gpcpid.compare.registry import parse_controllers

        names = parse_controllers(controllers)
        opt = CompareOptions(controllers=tuple(names), thruster=thruster, condition=condition,
                             runs=runs, duration=duration).checked()
        rows = run_compare(out, opt, progress=None if quiet else
                           (lambda msg: click.echo(msg, err=True)))
        n_sc = len({r["scenario"] for r in rows})
        click.echo(f"gpcpid compare: {len(names)} controllers x {n_sc} scenarios; wrote "
                   f"{out}/compare.csv, compare.md, compare.html and figures")

    return compare_cmd


def extend(main: click.Group, design_cmd: click.Command, simulate_cmd: click.Command,
           guarded: Callable[..., Any]) -> None:
    """Add ``--controller`` to ``design`` and ``simulate`` and the ``compare`` command."""
    _wrap(design_cmd, _design, guarded)
    _wrap(simulate_cmd, _simulate, guarded)
    main.add_command(compare_command(guarded))
    _ = sys  # (the library reads no sys.argv: only click does, in cli.main)
