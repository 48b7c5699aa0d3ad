"""Issue 20's flight of the paper's vehicle: the dive of ``examples/paper_flight.csv`` (48 km to
9 km through the paper's three conditions) with roll commands along it, flown with

* the gain schedule (``--schedule FILE``, e.g. ``examples/paper_schedule.csv``; without one the
  node designs along the trajectory, ``gpcpid fly``'s reference answer),
* the gains of each of the three points frozen for the whole flight,
* the schedule on the +-30 % corner the frozen-time analysis finds worst,
* the schedule with the trajectory flown 2x, 4x and 8x faster,

with the vehicle's sensor noise; prints per flight the commands meeting the tracking
specification (2 % settling within 2x the time-optimal bound, overshoot <= 5 %, no command on
a limit in steady flight) and the frozen-time verdict along the flight.

    python benchmarks/fly_paper.py [--schedule examples/paper_schedule.csv] [--markdown]
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gpcpid.control.schedule import read_schedule
from gpcpid.flight.fly import (
    flight_conditions,
    fly,
    frozen_controllers,
    node_controllers,
    schedule_controllers,
)
from gpcpid.flight.trajectory import Trajectory, read_trajectory
from gpcpid.flight.write import analyse_flight, worst_corner
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant.vehicle_file import load_vehicle

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = "steps:2=20,30=0,55=20,75=0"


def _row(label: str, flight, along) -> dict[str, object]:
    ph = [p for p in flight.phases if not p.hold]
    worst = max((p.settle_ratio or np.inf) for p in ph)
    over = max((p.overshoot or 0.0) for p in ph)
    sat = max(p.saturated_steady for p in flight.phases)
    return {"flight": label, "commands meeting": f"{sum(p.meets for p in flight.phases)} of "
            f"{len(flight.phases)}", "worst settle / bound": worst, "worst overshoot": over,
            "steady saturation": sat,
            "frozen-time: share of samples meeting": float(np.mean(along.passes)),
            "frozen-time Ms max": float(np.max(np.where(along.stable, along.ms, np.inf))),
            "verdict": "PASS" if flight.meets else "FAIL"}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--schedule", default=None)
    ap.add_argument("--markdown", action="store_true")
    ap.add_argument("--stride", type=int, default=None)
    a = ap.parse_args()
    veh = load_vehicle(ROOT / "examples" / "paper_vehicle.toml")
    tr = read_trajectory(ROOT / "examples" / "paper_flight.csv")
    kw = {"Ts": veh.Ts, "sensor_noise": veh.sensor_noise}
    t0 = time.process_time()
    cond = flight_conditions(veh, tr)
    if a.schedule:
        sc = read_schedule(a.schedule, Ts=veh.Ts, allow_failing_points=True)
        ctl = schedule_controllers(sc, cond, source={"schedule": a.schedule})
        spec = None
    else:
        ctl = node_controllers(cond, 8, design_autopilot, **kw)
        spec = ctl.designs[0].specification
    designs = {n: design_autopilot(veh.plant_at(n), **kw) for n in ("high", "middle", "low")}
    spec = spec or designs["middle"].specification
    rows = []
    f = fly(cond, ctl, reference=REFERENCE)
    rows.append(_row(f"schedule ({ctl.mode})", f, analyse_flight(f, spec, stride=a.stride)))
    for n, d in designs.items():
        fr = frozen_controllers(d, n)
        f = fly(cond, fr, reference=REFERENCE)
        rows.append(_row(f"{n} gains frozen", f, analyse_flight(f, spec, stride=a.stride)))

    def conditions(f1: float = 1.0, f2: float = 1.0):
        return flight_conditions(veh, tr, perturbation=(f1, f2))

    (f1, f2), _rank = worst_corner(conditions, lambda _c: ctl, spec, stride=a.stride)
    f = fly(conditions(f1, f2), ctl, reference=REFERENCE)
    rows.append(_row(f"schedule, worst corner A1 x {f1:g}, A2 x {f2:g}", f,
                     analyse_flight(f, spec, stride=a.stride)))
    for k in (2.0, 4.0, 8.0):
        tk = Trajectory(t=tr.t / k, qbar=tr.qbar, speed=tr.speed, altitude=tr.altitude)
        ck = flight_conditions(veh, tk)
        ctk = (schedule_controllers(sc, ck) if a.schedule else
               node_controllers(ck, 8, design_autopilot, **kw))
        ref = "steps:" + ",".join(f"{float(x.split('=')[0]) / k:g}={x.split('=')[1]}"
                                  for x in REFERENCE[6:].split(","))
        f = fly(ck, ctk, reference=ref)
        rows.append(_row(f"schedule, {k:g}x faster", f, analyse_flight(f, spec,
                                                                       stride=a.stride)))
    cpu = time.process_time() - t0
    keys = list(rows[0])
    if a.markdown:
        print("| " + " | ".join(keys) + " |")
        print("|" + "---|" * len(keys))
    for r in rows:
        vals = [f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()]
        print(("| " + " | ".join(vals) + " |") if a.markdown else "  ".join(vals))
    print(f"(reference {REFERENCE}; CPU {cpu:.0f} s)")


if __name__ == "__main__":
    main()
