"""Run a scenario and write its output directory (what ``gpcpid simulate`` does).

``DIR/trace.csv``   columns of :func:`gpcpid.files.tables.to_dataframe` (``t, reference, roll,
                    roll_rate, roll_measured, u_fin, u_thruster, act_fin, act_thruster, d_fin,
                    d_thruster, m_dis, error, reference_seen``; with ``[thruster] model = "pwpf"``
                    ``u_thruster`` is the valve command applied, -limit, 0 or +limit, and
                    ``u_thruster_command`` follows ``act_thruster``)
``DIR/metrics.json`` the run's metrics (:mod:`gpcpid.sim.metrics`; ``null`` where a metric
                    cannot be computed, with the reason under ``unavailable``), their options
                    and the run settings
``DIR/design.json``  the design (same JSON as ``gpcpid design --json``)
``DIR/roll.png``     roll / reference and commands

Everything is computed and written into a temporary directory first; ``DIR`` receives the
files only when all of them exist, in one atomic swap (:func:`gpcpid.files.outputs.staged_dir`:
the output rule, the lock, no temporary file left on any exit).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from gpcpid.files.outputs import check_out, staged_dir
from gpcpid.files.tables import json_dumps
from gpcpid.scenarios.schema import Scenario, build_simulation
from gpcpid.sim.metrics import unavailable_metrics

__all__ = ["run_scenario", "write_scenario_outputs"]


def run_scenario(sc: Scenario):
    """``(result, built)``: the :class:`~gpcpid.sim.simulate.SimulationResult` of the scenario and
    the objects of :func:`~gpcpid.scenarios.schema.build_simulation`."""
    from gpcpid.sim.simulate import simulate  # heavy: numba (the simulator's kernel)

    built = build_simulation(sc)
    res = simulate(built["plant"], built["controllers"], record=True, **built["kwargs"])
    return res, built


def write_scenario_outputs(sc: Scenario, out: str | Path) -> dict[str, Any]:
    """Simulate ``sc`` and write ``out`` (see the module docstring). Returns the metrics."""
    check_out(out, "simulate", "out")
    with staged_dir(out, "simulate", "out") as tmp:
        return _compute_and_write(sc, tmp)


def _compute_and_write(sc: Scenario, tmp: Path) -> dict[str, Any]:
    res, built = run_scenario(sc)
    design_dict = built["design_dict"]
    if design_dict is None:
        design_dict = built["design"].to_dict()
    met = res.metrics.run(0)
    kw = built["kwargs"]
    info = {
        "metrics": met,
        "unavailable": unavailable_metrics(res.metrics.options, int(res.t.size), res.Ts),
        "options": res.metrics.options.to_dict(),
        "run": {
            "name": sc.name,
            "condition": built["design_plant"].name,
            "actuators": sorted(built["controllers"]),
            "plant": built["plant"].to_dict(),
            "design_plant": built["design_plant"].to_dict(),
            "Ts": res.Ts,
            "duration": kw["duration"],
            "samples": int(res.t.size),
            "reference": kw["reference"].spec,
            "limits": kw["limits"],
            "limits_deg": {ch: [pid.u_min, pid.u_max]
                           for ch, pid in res.controllers[0].items()},
            "anti_windup": {ch: pid.anti_windup for ch, pid in res.controllers[0].items()},
            "noise_var": kw["noise_var"],
            "seed": kw["seed"],
            "disturbance": kw["disturbances"].to_dict(),
            "divergence_bound": kw["divergence_bound"],
            "thruster": ({"model": "pwpf", **kw["pwpf"].describe(res.Ts)} if "pwpf" in kw
                         else {"model": "continuous"}),
        },
    }
    res.to_csv(tmp / "trace.csv")
    (tmp / "metrics.json").write_text(json_dumps(info) + "\n")
    (tmp / "design.json").write_text(json_dumps(design_dict) + "\n")
    res.plot(0, tmp / "roll.png", title=sc.name or f"{built['design_plant'].name} altitude")
    return met
