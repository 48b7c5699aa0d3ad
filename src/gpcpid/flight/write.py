"""What ``gpcpid fly`` writes: the trace, the metrics per flight phase, the along-flight
analysis and the figures of one flight (:class:`gpcpid.flight.fly.Flight`).

Files (in an output directory the CLI stages and swaps in atomically):

``trace.csv``
    :meth:`Flight.columns`, full float precision: ``t, qbar, speed[, altitude]``, the
    simulator's signals (``reference, roll, roll_rate, roll_measured, u_fin, u_thruster,
    act_fin, act_thruster``), ``reference_seen``, ``A1, A2, KA3`` (the plant flown),
    ``{kp, ki, kd, tf, b}_{channel}`` (the gains in use), ``ff_fin, ff_thruster`` (the
    feedforward commands) and ``filter_tf``.
``metrics.json``
    ``flight`` (:meth:`Flight.summary`: the verdict, the mode, the specification), ``phases``
    (:class:`gpcpid.flight.phases.PhaseMetrics` per roll command), ``metrics`` (the
    simulator's whole-flight metrics) and ``along`` (:meth:`AlongFlight.summary`, when the
    analysis ran).
``along.csv``
    The frozen-time analysis at the analysed samples (:func:`gpcpid.flight.along.write_along_csv`).
``flight.png``, ``gains.png``, ``along.png``
    Roll and commands along the flight; the gains against time; frozen-time Ms, margins and
    disk margins with the specification's limits (:mod:`gpcpid.flight.plots`).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.analysis.specification import LoopSpecification
from gpcpid.files.jsonio import write_json
from gpcpid.flight.along import AlongFlight, along_flight, write_along_csv
from gpcpid.flight.fly import Flight, FlightConditions, FlightControllers
from gpcpid.flight.plots import along_figure, flight_figure, gains_figure

__all__ = ["CORNERS", "FLY_FILES", "analyse_conditions", "analyse_flight", "worst_corner",
           "write_flight"]

#: the +-30 % corners of (A1, A2) the frozen-time search for the worst perturbation tries
CORNERS = ((0.7, 0.7), (0.7, 1.3), (1.3, 0.7), (1.3, 1.3))

FLY_FILES = ("trace.csv", "metrics.json", "along.csv", "flight.png", "gains.png", "along.png")


def analyse_flight(flight: Flight, spec: LoopSpecification | None, *,
                   stride: int | None = None) -> AlongFlight:
    """The frozen-time analysis of ``flight``'s plant and controllers along it
    (:func:`gpcpid.flight.along.along_flight`; ``stride`` its choice of samples)."""
    return analyse_conditions(flight.conditions, flight.controllers, spec, stride=stride)


def analyse_conditions(cond: FlightConditions, controllers: FlightControllers,
                       spec: LoopSpecification | None, *, stride: int | None = None
                       ) -> AlongFlight:
    """The frozen-time analysis of the plant of ``cond`` and ``controllers`` at each of its
    samples (:func:`gpcpid.flight.along.along_flight`; ``stride`` its choice of samples),
    without flying them."""
    plants = [cond.plant(k) for k in range(cond.n)]
    ctls = [controllers.at(k) for k in range(cond.n)]
    return along_flight(plants, ctls, cond.Ts, times=cond.t, spec=spec, stride=stride)


def worst_corner(make_conditions: Any, controllers_for: Any, spec: LoopSpecification | None,
                 *, corners: Any = CORNERS, stride: int | None = None
                 ) -> tuple[tuple[float, float], dict[str, Any]]:
    """The perturbation the frozen-time analysis finds worst along the flight: for each
    corner ``(f1, f2)`` (factors on ``A1`` and ``A2``) the frozen loop along the flight
    (``make_conditions(f1, f2)`` gives the flight's conditions, ``controllers_for(cond)`` its
    controllers), ranked by the share of analysed samples that miss ``spec`` (an unstable
    sample counts as a miss), then by the largest ``Ms`` (an unstable sample: infinite).
    Returns the worst corner and the ranking (JSON-ready) for ``metrics.json``."""
    rank = []
    for f1, f2 in corners:
        cond = make_conditions(float(f1), float(f2))
        a = analyse_conditions(cond, controllers_for(cond), spec, stride=stride)
        ms = np.where(a.stable, a.ms, np.inf)
        miss = float(np.mean(~a.passes)) if spec is not None else float(np.mean(~a.stable))
        rank.append({"A1": float(f1), "A2": float(f2), "miss_share": miss,
                     "ms_max": float(np.max(ms)), "unstable_share": float(np.mean(~a.stable))})
    rank.sort(key=lambda r: (-r["miss_share"], -r["ms_max"]))
    best = rank[0]
    return (best["A1"], best["A2"]), {"chosen_by": "frozen-time analysis along the flight: "
                                      "largest share of samples missing the specification, "
                                      "then the largest Ms", "corners": rank}


def write_flight(flight: Flight, out: str | Path, *, along: AlongFlight | None = None,
                 figures: bool = True, extra: dict[str, Any] | None = None) -> dict[str, Any]:
    """Write ``flight``'s files into the directory ``out`` (module docstring); returns the
    metrics written to ``metrics.json``."""
    import pandas as pd  # heavy: pandas, only when a trace is written

    d = Path(out)
    cols = flight.columns()
    pd.DataFrame(cols).to_csv(d / "trace.csv", index=False, float_format="%.17g")
    met = flight.result.metrics
    info: dict[str, Any] = {
        "flight": flight.summary(),
        "phases": [p.to_dict() for p in flight.phases],
        "metrics": {k: _scalar(v) for k, v in met.run(0).items()},
    }
    if extra:
        info.update(extra)
    if along is not None:
        info["along"] = along.summary()
        write_along_csv(along, d / "along.csv")
    write_json(d / "metrics.json", info)
    if figures:
        v = flight.conditions.vehicle
        limits = {"fin": v.fin.limit, "thruster": v.thruster.limit}
        verdict = "meets" if flight.meets else "MISSES"
        title = (f"{flight.controllers.mode} gains, set point {flight.setpoint}: {verdict} the "
                 "tracking specification")
        flight_figure(cols, limits, d / "flight.png", title=title)
        gains_figure(cols, d / "gains.png", title=f"gains in use ({flight.controllers.mode})")
        if along is not None:
            along_figure(along, d / "along.png", title="frozen-time loop along the flight")
    return info


def _scalar(v: Any) -> Any:
    if isinstance(v, (np.floating, float)):
        return float(v)
    if isinstance(v, (np.integer, int)) and not isinstance(v, bool):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    return v
