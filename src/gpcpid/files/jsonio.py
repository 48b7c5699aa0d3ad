"""JSON output shared by every command: numbers are JSON numbers.

JSON has no infinity or NaN. A non-finite float (a margin that does not exist because the loop
never crosses, a metric of a diverged run) is written as ``null``; the key is always present.
numpy scalars and arrays are converted to Python numbers and lists.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["dumps", "jsonable", "write_json"]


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


def write_json(path: str | Path, obj: Any) -> None:
    """Write :func:`dumps` to ``path`` atomically (temporary file, then rename)."""
    import os
    import tempfile

    path = Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as fh:
            fh.write(dumps(obj))
            fh.write("\n")
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
