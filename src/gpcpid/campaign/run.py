"""In-process Monte Carlo campaigns: dispersed plants, one fixed autopilot, streaming metrics.

A campaign is a pure function of its :class:`CampaignSpec`. Run ``i`` draws everything from
``numpy.random.SeedSequence([seed, i])``: the first three 64-bit words ``w0, w1, w2`` of
``generate_state(3, uint64)`` give

* the run's noise seed ``w0`` (the ``seed`` column; ``simulate(plant_i, ..., seed=w0)``
  reproduces the run exactly),
* ``A1_i = A1 (1 + u (2 U1 - 1))`` and ``A2_i = A2 (1 + u (2 U2 - 1))`` with
  ``U_j = (w_j >> 11) 2^-53`` uniform on ``[0, 1)`` and ``u`` the uncertainty.

So a run's row does not depend on the chunking: :func:`run_chunk` computes runs ``[i0, i1)``
and any partition of ``[0, n)`` into chunks gives the same rows, bit for bit.

:func:`run_chunk` also accepts the JSON-able :meth:`CampaignSpec.to_definition` dict, so it can
serve as the chunk function of :mod:`gpcpid.campaign.executor`
(``"gpcpid.campaign.run:run_chunk"``).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from gpcpid.control.feedforward import Feedforward, build_feedforward, reference_plan
from gpcpid.control.pid import DiscretePid, PidGains
from gpcpid.control.pwpf import THRUSTER_MODELS, PwpfSettings
from gpcpid.control.reference_model import ReferenceModel
from gpcpid.defaults import DEFAULT_CHUNK, DEFAULT_DURATION, DEFAULT_UNCERTAINTY
from gpcpid.errors import InputError, check_finite, check_int_range, check_positive
from gpcpid.plant.roll import Actuator, RollPlant, Sensor
from gpcpid.sim.metrics import METRIC_NAMES, MetricOptions
from gpcpid.sim.signals import Disturbances, Reference, Step, TableReference, parse_reference

__all__ = [
    "CampaignResult",
    "CampaignSpec",
    "run_campaign",
    "run_chunk",
    "run_chunk_columns",
    "sample_runs",
    "summarize",
    "summarize_columns",
]

MAX_RUNS = 10_000_000
_INV53 = 1.0 / 9007199254740992.0


@dataclass(frozen=True)
class CampaignSpec:
    """Everything that defines a campaign's numbers.

    ``plant`` is the nominal plant (the one the controllers were designed for); each run
    disperses ``A1`` and ``A2`` uniformly by ``+-uncertainty`` (relative) around it.
    ``reference_model`` is the design's (:class:`gpcpid.control.reference_model.ReferenceModel`,
    ``AutopilotDesign.reference_model``; the controllers see its trajectory, the metrics the
    raw reference), None for none; ``feedforward`` the design's model-following feedforward
    (:class:`gpcpid.control.feedforward.Feedforward`, ``AutopilotDesign.feedforward``; needs the
    reference model), None for none. Stored in the definition as what rebuilds it (the
    channels, ``Ts`` and the filter's ``Tf``, with the nominal plant): the same numbers.
    """

    plant: RollPlant
    controllers: dict[str, DiscretePid]
    runs: int
    seed: int = 0
    uncertainty: float = DEFAULT_UNCERTAINTY
    duration: float = DEFAULT_DURATION
    reference: Reference = field(default_factory=lambda: Step(20.0))
    noise_var: float = 0.0
    disturbances: Disturbances = field(default_factory=Disturbances)
    limits: bool = True
    metric_options: MetricOptions = field(default_factory=MetricOptions)
    divergence_bound: float = 1e4
    thruster: str = "continuous"
    pwpf: Any = None
    reference_model: Any = None
    feedforward: Any = None

    def __post_init__(self) -> None:
        check_int_range("runs", self.runs, 1, MAX_RUNS)
        check_int_range("seed", self.seed, 0, 2**64 - 1)
        u = check_finite("uncertainty", self.uncertainty)
        if not 0.0 <= u < 1.0:
            raise InputError("uncertainty", "must be a relative dispersion in [0, 1)",
                             self.uncertainty)
        check_positive("duration", self.duration)
        nv = check_finite("noise", self.noise_var)
        if nv < 0:
            raise InputError("noise", "variance must be >= 0", self.noise_var)
        if not self.controllers:
            raise InputError("controllers", "need at least one actuator's controller")
        if self.reference_model is not None and not isinstance(self.reference_model,
                                                               ReferenceModel):
            raise InputError("reference_model", "must be a ReferenceModel or None",
                             type(self.reference_model).__name__)
        if self.feedforward is not None and (not isinstance(self.feedforward, Feedforward)
                                             or self.reference_model is None):
            raise InputError("feedforward", "must be a Feedforward (with a reference model) "
                             "or None", type(self.feedforward).__name__)
        object.__setattr__(self, "reference", parse_reference(self.reference))
        if self.thruster not in THRUSTER_MODELS:
            raise InputError("thruster", f"must be one of {list(THRUSTER_MODELS)}",
                             self.thruster)
        if self.thruster == "continuous" and self.pwpf is not None:
            raise InputError("pwpf", "modulator settings need thruster='pwpf'")
        if self.thruster == "pwpf":
            pw = PwpfSettings() if self.pwpf is None else self.pwpf
            if not isinstance(pw, PwpfSettings):
                raise InputError("pwpf", "must be PwpfSettings", type(pw).__name__)
            object.__setattr__(self, "pwpf", pw)

    def _sim_thruster(self) -> dict[str, Any]:
        """``simulate``'s thruster arguments (none for the continuous valve)."""
        return {"thruster": "pwpf", "pwpf": self.pwpf} if self.thruster == "pwpf" else {}

    # ---- JSON definition (for Dask workers and manifests)
    def to_definition(self) -> dict[str, Any]:
        """A JSON-able dict that :meth:`from_definition` turns back into an equal spec."""
        pl = self.plant

        def act(a: Actuator) -> dict[str, Any]:
            return {"w": a.w, "eta": a.eta, "delay": a.delay,
                    "limit": None if math.isinf(a.limit) else a.limit}

        ref = self.reference
        ref_d: Any = ({"t": list(ref.t), "values": list(ref.values), "source": ref.source}
                      if isinstance(ref, TableReference) else ref.spec)
        ctl = {}
        for ch, pid in self.controllers.items():
            d = dataclasses.asdict(pid)
            for k in ("u_min", "u_max", "rate_limit"):
                if math.isinf(d[k]):
                    d[k] = None if k == "rate_limit" else ("-inf" if d[k] < 0 else "inf")
            ctl[ch] = d
        d: dict[str, Any] = {
            "kind": "gpcpid-campaign", "version": 1,
            "runs": int(self.runs), "seed": int(self.seed),
            "uncertainty": float(self.uncertainty),
            "plant": {"name": pl.name, "A1": pl.A1, "A2": pl.A2, "KA3": pl.KA3,
                      "fin": act(pl.fin), "thruster": act(pl.thruster),
                      "sensor": {"k": pl.sensor.k, "wn": pl.sensor.wn, "xi": pl.sensor.xi}},
            "controllers": ctl,
            "duration": float(self.duration), "reference": ref_d,
            "noise_var": float(self.noise_var), "disturbances": self.disturbances.to_dict(),
            "limits": bool(self.limits), "metrics": self.metric_options.to_dict(),
            "divergence_bound": float(self.divergence_bound),
        }
        if self.thruster == "pwpf":  # (absent for the continuous valve: older definitions)
            d["thruster"] = "pwpf"
            d["pwpf"] = self.pwpf.to_dict()
        if self.reference_model is not None:  # (absent without one: older definitions)
            d["reference_model"] = self.reference_model.to_dict()
        if self.feedforward is not None:  # (absent without one: older definitions)
            ff = self.feedforward
            d["feedforward"] = {"channels": [ch for ch, s in zip(("fin", "thruster"), ff.shares,
                                                                 strict=True) if s != 0.0],
                                "Ts": ff.Ts, "filter_tf": ff.filter_tf}
        return d

    @classmethod
    def from_definition(cls, d: dict[str, Any]) -> CampaignSpec:
        if d.get("kind") != "gpcpid-campaign":
            raise InputError("definition", "not a gpcpid campaign definition")
        p = d["plant"]

        def act(a: dict[str, Any], name: str) -> Actuator:
            lim = math.inf if a["limit"] is None else a["limit"]
            return Actuator(w=a["w"], eta=a["eta"], delay=a["delay"], limit=lim, name=name)

        plant = RollPlant(A1=p["A1"], A2=p["A2"], KA3=p["KA3"], fin=act(p["fin"], "fin"),
                          thruster=act(p["thruster"], "thruster"), sensor=Sensor(**p["sensor"]),
                          name=p["name"])
        ctl = {}
        for ch, c in d["controllers"].items():
            c = dict(c)
            g = PidGains(**c.pop("gains"))
            for k in ("u_min", "u_max"):
                c[k] = float(c[k])
            c["rate_limit"] = math.inf if c["rate_limit"] is None else c["rate_limit"]
            ctl[ch] = DiscretePid(gains=g, **c)
        ref = d["reference"]
        ref_o = (TableReference(tuple(ref["t"]), tuple(ref["values"]), ref.get("source", "table"))
                 if isinstance(ref, dict) else parse_reference(ref))
        m = d["metrics"]
        opts = MetricOptions(rise_low=m["rise_low"], rise_high=m["rise_high"],
                             settling_band=m["settling_band"], steady_window=m["steady_window"],
                             variance_window=tuple(m["variance_window"]))
        return cls(plant=plant, controllers=ctl, runs=d["runs"], seed=d["seed"],
                   uncertainty=d["uncertainty"], duration=d["duration"], reference=ref_o,
                   noise_var=d["noise_var"], disturbances=Disturbances(**d["disturbances"]),
                   limits=d["limits"], metric_options=opts,
                   divergence_bound=d["divergence_bound"],
                   thruster=d.get("thruster", "continuous"),
                   pwpf=_pwpf_from(d.get("pwpf")),
                   reference_model=_reference_model_from(d.get("reference_model")),
                   feedforward=_feedforward_from(d.get("feedforward"), plant))


def _feedforward_from(d: dict[str, Any] | None, plant: RollPlant) -> Any:
    if d is None:
        return None
    return build_feedforward(plant, d["channels"], d["Ts"], d["filter_tf"])


def _reference_model_from(d: dict[str, Any] | None) -> Any:
    if d is None:
        return None
    return ReferenceModel(accel=d["accel"], omega=d.get("omega"))


def _pwpf_from(d: dict[str, Any] | None) -> Any:
    if d is None:
        return None
    return PwpfSettings(**d)


def sample_runs(spec: CampaignSpec, i0: int, i1: int) -> dict[str, np.ndarray]:
    """The random draws of runs ``[i0, i1)``: ``run``, ``seed`` (uint64), ``A1``, ``A2``."""
    # deferred: numba (the compiled seeding), only when runs are drawn
    from gpcpid.campaign.seeding import run_words

    # row j: SeedSequence([seed, i0 + j]).generate_state(3, uint64), compiled (seeding.py)
    words = run_words(int(spec.seed), i0, i1)
    u1 = (words[:, 1] >> np.uint64(11)).astype(np.float64) * _INV53
    u2 = (words[:, 2] >> np.uint64(11)).astype(np.float64) * _INV53
    unc = float(spec.uncertainty)
    return {"run": np.arange(i0, i1, dtype=np.int64), "seed": words[:, 0].copy(),
            "A1": spec.plant.A1 * (1.0 + unc * (2.0 * u1 - 1.0)),
            "A2": spec.plant.A2 * (1.0 + unc * (2.0 * u2 - 1.0))}


def run_chunk_columns(spec: CampaignSpec | dict[str, Any], i0: int, i1: int
                      ) -> dict[str, np.ndarray]:
    """The rows of :func:`run_chunk` as columns (name -> 1-D array, in :func:`run_chunk`'s
    order): what ``gpcpid campaign`` writes, without pandas (whose import costs ~0.4 s of the
    command's start-up)."""
    from gpcpid.sim.simulate import simulate  # deferred: numba (the kernel), only to run


    if isinstance(spec, dict):
        spec = CampaignSpec.from_definition(spec)
    i0 = check_int_range("i0", i0, 0, spec.runs)
    i1 = check_int_range("i1", i1, i0, spec.runs)
    cols: dict[str, Any] = sample_runs(spec, i0, i1)
    if i1 > i0:
        plants = [spec.plant.replace(A1=float(a1), A2=float(a2))
                  for a1, a2 in zip(cols["A1"], cols["A2"], strict=True)]
        seeds = [int(s) for s in cols["seed"]] if spec.noise_var > 0 else 0
        res = simulate(plants, spec.controllers, duration=spec.duration,
                       reference=spec.reference, disturbances=spec.disturbances,
                       noise_var=spec.noise_var, seed=seeds, limits=spec.limits,
                       record=False, metric_options=spec.metric_options,
                       divergence_bound=spec.divergence_bound,
                       reference_model=reference_plan(spec.reference_model, spec.feedforward),
                       **spec._sim_thruster())
        cols.update(res.metrics.columns())
    else:
        cols.update({name: np.zeros(0, dtype=bool if name == "diverged" else float)
                     for name in METRIC_NAMES})
    return cols


def run_chunk(spec: CampaignSpec | dict[str, Any], i0: int, i1: int):
    """Runs ``[i0, i1)`` of a campaign as a pandas DataFrame, one row per run: ``run``,
    ``seed``, ``A1``, ``A2`` and every metric of :data:`gpcpid.sim.metrics.METRIC_NAMES`
    (including ``diverged``); the columns of :func:`run_chunk_columns`."""
    import pandas as pd  # heavy: pandas, only for the DataFrame API

    return pd.DataFrame(run_chunk_columns(spec, i0, i1))


def summarize_columns(col: Callable[[str], np.ndarray], has: Callable[[str], bool]
                      ) -> dict[str, Any]:
    """Per metric ``p5, p50, p95, mean, min, max`` over the runs that did not diverge and have
    a finite value (``n`` says how many), plus ``runs`` and ``diverged`` counts. ``col(name)``
    returns one column of the runs table (so a caller can read it one column at a time);
    ``has(name)`` says whether the column exists."""
    div = col("diverged").astype(bool)
    ok = ~div
    out: dict[str, Any] = {"runs": int(div.size), "diverged": int(div.sum()), "metrics": {}}
    for name in METRIC_NAMES:
        if name in ("diverged", "divergence_time"):
            continue
        v = col(name).astype(float)[ok]
        v = v[np.isfinite(v)]
        if v.size:
            p5, p50, p95 = np.percentile(v, [5, 50, 95])
            st = {"n": int(v.size), "p5": float(p5), "p50": float(p50), "p95": float(p95),
                  "mean": float(np.mean(v)), "min": float(np.min(v)), "max": float(np.max(v))}
        else:
            st = {"n": 0, "p5": None, "p50": None, "p95": None, "mean": None, "min": None,
                  "max": None}
        out["metrics"][name] = st
    for name in ("A1", "A2"):
        if has(name):
            v = col(name).astype(float)
            out.setdefault("parameters", {})[name] = {"min": float(v.min()),
                                                      "max": float(v.max()),
                                                      "mean": float(v.mean())}
    return out


def summarize(df: Any) -> dict[str, Any]:
    """:func:`summarize_columns` of a runs DataFrame."""
    return summarize_columns(lambda name: df[name].to_numpy(), lambda name: name in df)


@dataclass(frozen=True, eq=False)
class CampaignResult:
    """``runs``: DataFrame (one row per run, sorted by run); ``summary``: :func:`summarize`."""

    runs: Any
    summary: dict[str, Any]
    spec: CampaignSpec


def run_campaign(spec: CampaignSpec, *, chunk_size: int = DEFAULT_CHUNK,
                 progress: Callable[[int, int], None] | None = None) -> CampaignResult:
    """All runs of ``spec`` in this process, chunk by chunk (memory bounded by the chunk size,
    parallel over runs inside a chunk). ``progress(done, total)`` is called after each chunk."""
    import pandas as pd  # heavy: pandas, only for the DataFrame API

    chunk_size = check_int_range("chunk_size", chunk_size, 1, MAX_RUNS)
    parts = []
    done = 0
    for a in range(0, spec.runs, chunk_size):
        b = min(spec.runs, a + chunk_size)
        parts.append(run_chunk(spec, a, b))
        done = b
        if progress is not None:
            progress(done, spec.runs)
    df = pd.concat(parts, ignore_index=True) if len(parts) > 1 else parts[0]
    summ = summarize(df)
    return CampaignResult(runs=df, summary=summ, spec=spec)


