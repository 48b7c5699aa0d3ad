"""JSON output shared by every command: numbers are JSON numbers.

JSON has no infinity or NaN. A non-finite float (a margin that does not exist because the loop
never crosses, a metric of a diverged run) is written as ``null``; the key is always present.
numpy scalars and arrays are converted to Python numbers and lists.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.files.modes import public_mode

__all__ = ["dumps", "insert_after", "jsonable", "replaced_atomically", "write_json"]


def insert_after(d: dict[str, Any], after: str, key: str, value: Any) -> dict[str, Any]:
    """A copy of ``d`` with ``key: value`` right after the key ``after`` (at the end when ``d``
    has no ``after``), so that a record added to a JSON document sits where readers look."""
    out: dict[str, Any] = {}
    for k, v in d.items():
        out[k] = v
        if k == after:
            out[key] = value
    out.setdefault(key, value)
    return out


def jsonable(obj: Any, digits: int | None = None) -> Any:
    """A copy of ``obj`` made of dicts, lists, str, bool, int, finite float and None; floats
    rounded to ``digits`` significant digits when given."""
    if isinstance(obj, dict):
        return {str(k): jsonable(v, digits) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [jsonable(v, digits) for v in obj]
    if isinstance(obj, np.ndarray):
        return [jsonable(v, digits) for v in obj.tolist()]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        x = float(obj)
        if not math.isfinite(x):
            return None
        return x if digits is None else float(f"{x:.{digits}g}")
    return obj


def dumps(obj: Any, indent: int | None = 2) -> str:
    """``json.dumps`` of :func:`jsonable` (strict: no NaN or Infinity tokens)."""
    return json.dumps(jsonable(obj), indent=indent, allow_nan=False)


@contextlib.contextmanager
def replaced_atomically(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a hidden temporary path beside ``path`` (``.NAME.tmp-<uuid>``) for the caller to
    write; on success the file is fsync'ed and renamed over ``path`` (:func:`os.replace`), so
    ``path`` holds the old or the new content whatever kills the process; on any failure the
    temporary file is removed. Shared by :func:`write_json` and the campaign's Parquet parts."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{uuid.uuid4().hex}")
    try:
        yield tmp
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        public_mode(tmp, directory=False)  # the umask's mode, whatever made the file
        os.replace(tmp, path)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def write_json(path: str | os.PathLike[str], obj: Any) -> None:
    """Write :func:`dumps` of ``obj`` (indented strict JSON, non-finite numbers as ``null``)
    and a newline to ``path`` atomically (:func:`replaced_atomically`). The one JSON writer
    of the package's outputs (campaign manifests and summaries, sweeps)."""
    data = (dumps(obj) + "\n").encode()
    with replaced_atomically(path) as tmp, open(tmp, "wb") as f:
        f.write(data)
