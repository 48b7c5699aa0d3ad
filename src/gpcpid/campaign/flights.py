"""Flight campaigns: thousands of dispersed flights of one vehicle along one trajectory, in the
resumable campaign directory of :mod:`gpcpid.campaign.executor` (the same guarantees as the
plant campaigns: parts written atomically, a changed definition refused, a killed driver
resumed; in process or on Dask).

A campaign is a pure function of its :class:`FlightCampaignSpec`. Flight ``i`` draws from
``numpy.random.SeedSequence([seed, i])`` (its three words ``w0, w1, w2``, as
:mod:`gpcpid.campaign.run`) and from ``SeedSequence([seed ^ SPEED_SALT, i])`` (its first word
``v0``), with ``U(w) = (w >> 11) 2^-53`` uniform on ``[0, 1)``:

* the noise seed ``w0``;
* the aerodynamic derivatives: ``Cl_delta_a x (1 + u (2 U(w1) - 1))`` and
  ``Cl_p x (1 + u (2 U(w2) - 1))``, i.e. the plant's ``A1`` and ``A2`` scaled by those factors
  along the whole flight (``u`` the ``uncertainty``); the autopilot's model (what its
  reference model and feedforward use) stays the nominal vehicle;
* the trajectory: the speed profile scaled by ``1 + s (2 U(v0) - 1)`` (``s`` the
  ``speed_scatter``), the altitude profile unchanged, so the dynamic pressure scales with the
  factor's square; the scheduling variables the autopilot reads are the dispersed flight's.

Each flight is judged by the roll-tracking specification (:mod:`gpcpid.flight.phases`):
``meets`` (every command), the worst settling ratio, overshoot and steady saturation, and
the simulator's whole-flight metrics. A flight's row does not depend on the chunking.
"""

from __future__ import annotations

import functools
import json
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.campaign.directory import campaign_definition
from gpcpid.campaign.executor import execute
from gpcpid.campaign.store import PARTS, definition_hash, part_files
from gpcpid.control.schedule import read_schedule
from gpcpid.defaults import DEFAULT_FLY_NODES, DEFAULT_REFERENCE_AUTHORITY, DEFAULT_UNCERTAINTY
from gpcpid.errors import InputError, check_finite, check_int_range
from gpcpid.files.jsonio import write_json
from gpcpid.flight.fly import (
    FlightConditions,
    flight_conditions,
    fly,
    frozen_controllers,
    node_controllers,
    schedule_controllers,
)
from gpcpid.flight.phases import TrackingSpec
from gpcpid.flight.trajectory import Trajectory
from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.plant.vehicle import Vehicle

__all__ = [
    "CHUNK_FN",
    "DEFAULT_SPEED_SCATTER",
    "FlightCampaignSpec",
    "load_flights",
    "run_flight_campaign_dir",
    "run_flight_chunk",
    "sample_flights",
    "summarize_flights",
]

CHUNK_FN = "gpcpid.campaign.flights:run_flight_chunk"
DEFAULT_SPEED_SCATTER = 0.05
SPEED_SALT = 0x9E3779B97F4A7C15
MAX_FLIGHTS = 1_000_000
_INV53 = 1.0 / 9007199254740992.0
_WORST = 10


@dataclass(frozen=True, eq=False)
class FlightCampaignSpec:
    """Everything that defines a flight campaign's numbers (module docstring).

    ``vehicle_data`` is the vehicle file's content (the TOML as a mapping,
    :func:`gpcpid.plant.vehicle_file.parse_vehicle` builds the vehicle from it);
    ``controllers`` ``"schedule"`` (``schedule_text``: the ``schedule.csv``), ``"frozen"``
    (``point``) or ``"nodes"`` (``nodes``): as ``gpcpid fly``."""

    vehicle_data: dict[str, Any]
    trajectory: Trajectory
    runs: int
    controllers: str = "nodes"
    schedule_text: str | None = None
    point: str | None = None
    nodes: int = DEFAULT_FLY_NODES
    seed: int = 0
    uncertainty: float = DEFAULT_UNCERTAINTY
    speed_scatter: float = DEFAULT_SPEED_SCATTER
    reference: str = "step:20"
    setpoint: str = "feedforward"
    authority: float = DEFAULT_REFERENCE_AUTHORITY
    noise_var: float | None = None
    duration: float | None = None
    spec: TrackingSpec = field(default_factory=TrackingSpec)

    def __post_init__(self) -> None:
        check_int_range("runs", self.runs, 1, MAX_FLIGHTS)
        check_int_range("seed", self.seed, 0, 2**63 - 1)
        for name in ("uncertainty", "speed_scatter"):
            v = check_finite(name, getattr(self, name))
            if not 0 <= v < 1:
                raise InputError(name, "must be a fraction in [0, 1)", v)
        if self.controllers not in ("schedule", "frozen", "nodes"):
            raise InputError("controllers", "must be schedule, frozen or nodes",
                             self.controllers)
        if self.controllers == "schedule" and not self.schedule_text:
            raise InputError("schedule", "a schedule campaign needs the schedule's text")
        if self.controllers == "frozen" and not self.point:
            raise InputError("point", "a frozen-gains campaign needs the vehicle's point")

    def vehicle(self) -> Vehicle:
        return _vehicle(json.dumps(self.vehicle_data, sort_keys=True))

    def to_definition(self) -> dict[str, Any]:
        tr = self.trajectory
        return {
            "kind": "flights", "vehicle": self.vehicle_data,
            "trajectory": {"t": tr.t.tolist(), "qbar": tr.qbar.tolist(),
                           "speed": tr.speed.tolist(),
                           "altitude": None if tr.altitude is None else tr.altitude.tolist(),
                           "source": tr.source},
            "runs": int(self.runs), "controllers": self.controllers,
            "schedule_text": self.schedule_text, "point": self.point, "nodes": int(self.nodes),
            "seed": int(self.seed), "uncertainty": float(self.uncertainty),
            "speed_scatter": float(self.speed_scatter), "reference": self.reference,
            "setpoint": self.setpoint, "authority": float(self.authority),
            "noise_var": self.noise_var, "duration": self.duration,
            "spec": {"band": self.spec.band, "settle_factor": self.spec.settle_factor,
                     "overshoot_cap": self.spec.overshoot_cap,
                     "hold_tolerance": self.spec.hold_tolerance},
        }

    @classmethod
    def from_definition(cls, d: dict[str, Any]) -> FlightCampaignSpec:
        if d.get("kind") != "flights":
            raise InputError("definition", "is not a flight campaign's")
        t = d["trajectory"]
        tr = Trajectory(t=np.asarray(t["t"], dtype=float), qbar=np.asarray(t["qbar"], float),
                        speed=np.asarray(t["speed"], dtype=float),
                        altitude=None if t["altitude"] is None else
                        np.asarray(t["altitude"], dtype=float), source=t.get("source", ""))
        return cls(vehicle_data=d["vehicle"], trajectory=tr, runs=int(d["runs"]),
                   controllers=d["controllers"], schedule_text=d["schedule_text"],
                   point=d["point"], nodes=int(d["nodes"]), seed=int(d["seed"]),
                   uncertainty=float(d["uncertainty"]),
                   speed_scatter=float(d["speed_scatter"]), reference=d["reference"],
                   setpoint=d["setpoint"], authority=float(d["authority"]),
                   noise_var=d["noise_var"], duration=d["duration"],
                   spec=TrackingSpec(**d["spec"]))


@functools.lru_cache(maxsize=4)
def _vehicle(text: str) -> Vehicle:
    from gpcpid.plant.vehicle_file import parse_vehicle  # pydantic, where it is used

    return parse_vehicle(json.loads(text))


def _uniform(w: np.ndarray) -> np.ndarray:
    return (w >> np.uint64(11)).astype(np.float64) * _INV53


def sample_flights(spec: FlightCampaignSpec, i0: int, i1: int) -> dict[str, np.ndarray]:
    """The random draws of flights ``[i0, i1)``: ``run``, ``seed`` (uint64), the factors
    ``f_Cl_delta_a``, ``f_Cl_p`` and ``f_speed`` (module docstring)."""
    from gpcpid.campaign.seeding import run_words  # numba (the compiled seeding)

    w = run_words(int(spec.seed), i0, i1)
    v = run_words(int(spec.seed) ^ SPEED_SALT, i0, i1)
    u, s = float(spec.uncertainty), float(spec.speed_scatter)
    return {"run": np.arange(i0, i1, dtype=np.int64), "seed": w[:, 0].copy(),
            "f_Cl_delta_a": 1.0 + u * (2.0 * _uniform(w[:, 1]) - 1.0),
            "f_Cl_p": 1.0 + u * (2.0 * _uniform(w[:, 2]) - 1.0),
            "f_speed": 1.0 + s * (2.0 * _uniform(v[:, 0]) - 1.0)}


def _dispersed_trajectory(tr: Trajectory, f_speed: float) -> Trajectory:
    if f_speed == 1.0:
        return tr
    return Trajectory(t=tr.t, qbar=tr.qbar * (f_speed * f_speed), speed=tr.speed * f_speed,
                      altitude=tr.altitude, source=f"{tr.source} x speed {f_speed:.6g}")


@functools.lru_cache(maxsize=2)
def _controllers(definition_text: str) -> Any:
    """The campaign's controllers, built once per process (the designs of ``nodes`` cost
    seconds each): for ``schedule`` the Schedule, else the per-sample controllers of the
    nominal flight (they depend on time only)."""

    spec = FlightCampaignSpec.from_definition(json.loads(definition_text))
    veh = spec.vehicle()
    kw = {"Ts": veh.Ts, "sensor_noise": veh.sensor_noise}
    if spec.controllers == "schedule":
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "schedule.csv"
            p.write_text(spec.schedule_text or "")
            return read_schedule(p, Ts=veh.Ts, allow_failing_points=True)
    if spec.controllers == "frozen":
        return frozen_controllers(design_autopilot(veh.plant_at(spec.point or ""), **kw),
                                  spec.point or "")
    cond = flight_conditions(veh, spec.trajectory, duration=spec.duration)
    return node_controllers(cond, spec.nodes, design_autopilot, **kw)


def _one_flight(spec: FlightCampaignSpec, ctl_src: Any, cond: FlightConditions, seed: int
                ) -> dict[str, Any]:
    """One dispersed flight, flown as ``gpcpid fly`` flies it, and its verdicts."""
    ctl = (schedule_controllers(ctl_src, cond) if spec.controllers == "schedule"
           else ctl_src)
    f = fly(cond, ctl, reference=spec.reference, setpoint=spec.setpoint,
            authority=spec.authority, noise_var=spec.noise_var, seed=seed, spec=spec.spec)
    ph = f.phases
    steps = [p for p in ph if not p.hold]

    def worst(vals: list[float | None], none: float) -> float:
        v = [none if x is None else x for x in vals]
        return float(max(v)) if v else 0.0

    m = f.result.metrics.run(0)
    return {"meets": f.meets, "phases_meeting": int(sum(p.meets for p in ph)),
            "worst_settle_ratio": worst([p.settle_ratio for p in steps], math.inf),
            "worst_overshoot": worst([p.overshoot for p in steps], math.inf),
            "worst_steady_saturation": worst([p.saturated_steady for p in ph], 0.0),
            "iae": float(m["iae"]), "diverged": bool(m["diverged"])}


def run_flight_chunk(spec: FlightCampaignSpec | dict[str, Any], i0: int, i1: int):
    """Flights ``[i0, i1)`` as a pandas DataFrame, one row per flight: the draws of
    :func:`sample_flights` and the verdicts of the module docstring."""
    import pandas as pd  # heavy: pandas, only for the DataFrame API

    if isinstance(spec, dict):
        text = json.dumps(spec, sort_keys=True)
        spec = FlightCampaignSpec.from_definition(spec)
    else:
        text = json.dumps(spec.to_definition(), sort_keys=True)
    i0 = check_int_range("i0", i0, 0, spec.runs)
    i1 = check_int_range("i1", i1, i0, spec.runs)
    cols = sample_flights(spec, i0, i1)
    ctl_src = _controllers(_strip_runtime(text))
    veh = spec.vehicle()
    rows = []
    for j in range(i1 - i0):
        tr = _dispersed_trajectory(spec.trajectory, float(cols["f_speed"][j]))
        cond = flight_conditions(veh, tr, duration=spec.duration,
                                 perturbation=(float(cols["f_Cl_delta_a"][j]),
                                               float(cols["f_Cl_p"][j])))
        rows.append(_one_flight(spec, ctl_src, cond, int(cols["seed"][j])))
    out = dict(cols)
    for key in ("meets", "phases_meeting", "worst_settle_ratio", "worst_overshoot",
                "worst_steady_saturation", "iae", "diverged"):
        out[key] = np.array([r[key] for r in rows])
    return pd.DataFrame(out)


def _strip_runtime(text: str) -> str:
    """The definition without what does not change the controllers (gpcpid's campaign store
    adds its version and code fingerprint)."""
    d = json.loads(text)
    for k in ("gpcpid_version", "gpcpid_code"):
        d.pop(k, None)
    d.update(runs=1, seed=0, uncertainty=0.0, speed_scatter=0.0)
    return json.dumps(d, sort_keys=True)


def summarize_flights(df: Any, worst: int = _WORST) -> dict[str, Any]:
    """The fraction of flights meeting the tracking specification, the divergences, and the
    ``worst`` flights (by settling ratio, then overshoot) with their seeds and draws."""
    n = len(df)
    if n == 0:
        return {"flights": 0, "meets_fraction": None, "worst": []}
    key = np.lexsort((-df["worst_overshoot"].to_numpy(), -df["worst_settle_ratio"].to_numpy()))
    rows = []
    for i in key[:worst]:
        r = df.iloc[int(i)]
        rows.append({"run": int(r["run"]), "seed": int(r["seed"]), "meets": bool(r["meets"]),
                     "f_Cl_delta_a": float(r["f_Cl_delta_a"]), "f_Cl_p": float(r["f_Cl_p"]),
                     "f_speed": float(r["f_speed"]),
                     "worst_settle_ratio": float(r["worst_settle_ratio"]),
                     "worst_overshoot": float(r["worst_overshoot"])})
    return {"flights": int(n), "meets_fraction": float(np.mean(df["meets"].to_numpy())),
            "meeting": int(np.sum(df["meets"].to_numpy())),
            "diverged": int(np.sum(df["diverged"].to_numpy())),
            "median_iae": float(np.median(df["iae"].to_numpy())), "worst": rows}


def run_flight_campaign_dir(spec: FlightCampaignSpec, out: str | Path, *,
                            chunk_size: int = 16, workers: int | None = None,
                            scheduler: str | None = None, client: Any = None,
                            progress: bool = False,
                            on_repair: Any = None) -> dict[str, Any]:
    """Run (or resume) the flight campaign ``spec`` into the campaign directory ``out``
    (:func:`gpcpid.campaign.executor.execute`: in process, or on Dask with ``workers``
    processes / at ``scheduler`` / on ``client``) and write ``out/summary.json``
    (:func:`summarize_flights` plus the timing: ``wall_s``, ``flights_computed``,
    ``s_per_flight`` of the flights this call computed)."""

    defn = campaign_definition(spec)
    res = execute(out, defn, spec.runs, CHUNK_FN, chunk_size=chunk_size, workers=workers,
                  scheduler=scheduler, client=client, progress=progress, on_repair=on_repair)
    summ = summarize_flights(load_flights(out))
    summ.update({"hash": definition_hash(defn), "chunk_size": res.chunk_size,
                 "chunks_total": res.chunks_total, "chunks_computed": res.chunks_computed,
                 "chunks_skipped": res.chunks_skipped, "flights_computed": res.runs_computed,
                 "wall_s": res.wall_s, "workers": res.workers, "scheduler": res.scheduler,
                 "s_per_flight": (res.wall_s / res.runs_computed) if res.runs_computed
                 else None})
    write_json(Path(out) / "summary.json", summ)
    return summ


def load_flights(out: str | Path) -> Any:
    """The flights of a campaign directory as one DataFrame (ordered by ``run``)."""
    import pandas as pd  # heavy: pandas and pyarrow, where they are used


    files = part_files(Path(out) / PARTS)
    df = pd.concat([pd.read_parquet(f) for f in files], ignore_index=True)
    return df.sort_values("run", kind="stable").reset_index(drop=True)
