"""Tables and files from simulation results (pandas, CSV, JSON, atomic writes).

``to_dataframe(result, run)`` columns: ``t, reference, roll, roll_rate, roll_measured, u_fin,
u_thruster, act_fin, act_thruster`` (see :class:`gpcpid.sim.simulate.SimulationResult`; with the
on/off valve ``u_thruster`` is the valve command applied, ``-limit``, 0 or ``+limit``, followed
by ``u_thruster_command``, the autopilot's command before the modulator), then the
disturbance inputs ``d_fin, d_thruster, m_dis``, ``error = reference - roll`` and
``reference_seen``, the reference the controllers see (the reference model's trajectory when
the design has one, e.g. a feedforward's model response; else equal to ``reference``).
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.errors import InputError
from gpcpid.files.jsonio import dumps
from gpcpid.files.modes import public_mode

__all__ = ["json_dumps", "to_csv", "to_dataframe"]


def to_dataframe(result: Any, run: int | None = 0):
    """One run (``run=i``) or all runs (``run=None``, long format with a ``run`` column)."""
    import pandas as pd  # heavy: pandas, only for the DataFrame API

    if result.traces is None:
        raise InputError("record", "traces were not recorded (simulate(..., record=True))")
    runs = range(result.batch) if run is None else [run]
    frames = []
    for i in runs:
        if not (isinstance(i, (int, np.integer)) and 0 <= i < result.batch):
            raise InputError("run", f"must be an integer in [0, {result.batch - 1}]", i)
        cols: dict[str, Any] = {}
        if run is None:
            cols["run"] = np.full(result.t.size, int(i))
        cols["t"] = result.t
        for j, name in enumerate(result.signals):
            cols[name] = result.traces[i, :, j]
        cmd = getattr(result, "thruster_command", None)
        if cmd is not None:  # on/off valve: the autopilot's command before the modulator
            cols["u_thruster_command"] = cmd[i]
        cols["d_fin"] = result.inputs[:, 0]
        cols["d_thruster"] = result.inputs[:, 1]
        cols["m_dis"] = result.inputs[:, 2]
        cols["error"] = cols["reference"] - cols["roll"]
        cols["reference_seen"] = _reference_seen(result, int(i), cols["reference"])
        frames.append(pd.DataFrame(cols))
    return frames[0] if len(frames) == 1 else pd.concat(frames, ignore_index=True)


def _reference_seen(result: Any, i: int, reference: np.ndarray) -> np.ndarray:
    """Run ``i``'s reference as its controllers see it (``result.reference_seen``: one row per
    run, one row shared by all, or a single trace; absent: the raw reference)."""
    seen = getattr(result, "reference_seen", None)
    if seen is None:
        return reference
    seen = np.asarray(seen)
    if seen.ndim == 1:
        return seen
    return seen[i if seen.shape[0] > 1 else 0]


def to_csv(result: Any, path: Any, run: int | None = 0) -> None:
    """Write :func:`to_dataframe` as CSV (full float precision), atomically."""
    df = to_dataframe(result, run)
    p = Path(path)
    with _atomic_file(p) as tmp:
        df.to_csv(tmp, index=False, float_format="%.17g")


def json_dumps(data: Any) -> str:
    """Strict JSON (no NaN/Infinity tokens; non-finite numbers become ``null``): see
    :mod:`gpcpid.files.jsonio`."""
    return dumps(data)


@contextlib.contextmanager
def _atomic_file(path: Path) -> Iterator[str]:
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    os.close(fd)
    try:
        yield tmp
        public_mode(tmp, directory=False)  # mkstemp's 0600 would survive the rename
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
