"""numpy <-> Arrow for the campaign's columns without pandas.

pyarrow's own conversions (``pa.array``, ``pa.table``, ``Array.to_numpy``,
``pq.read_table``) import pandas on first use when it is installed (pyarrow's pandas shim),
which costs ``gpcpid campaign`` ~0.4 s of start-up for nothing: its columns are plain
float64, int64, uint64 and bool arrays without nulls. These two helpers move exactly those
through Arrow buffers (``Array.from_buffers`` / the data buffer), and fall back to pyarrow's
conversion for anything else. The files written are the same Parquet (same schema, same
values) as ``pa.Table.from_pandas`` gives; ``tests/test_campaign.py`` checks it against
pandas.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["read_column", "table_from_columns"]

# numpy dtype -> the pyarrow type factory of the same name (both directions use this table)
_TYPES = {np.dtype(name): name for name in ("float64", "int64", "uint64")}


def _array(v: Any) -> Any:
    import pyarrow as pa  # heavy: pyarrow, only where tables are built

    a = np.ascontiguousarray(v)
    if a.ndim == 1 and a.dtype == np.bool_:
        bits = np.packbits(a, bitorder="little")
        return pa.Array.from_buffers(pa.bool_(), a.size, [None, pa.py_buffer(bits)])
    if a.ndim == 1 and a.dtype in _TYPES:
        return pa.Array.from_buffers(getattr(pa, _TYPES[a.dtype])(), a.size,
                                     [None, pa.py_buffer(a)])
    return pa.array(a)  # (anything else: pyarrow's conversion)


def table_from_columns(cols: Mapping[str, Any]) -> Any:
    """A ``pyarrow.Table`` of the 1-D arrays ``cols`` (name -> array), in their order."""
    import pyarrow as pa  # heavy: pyarrow, only where tables are built

    return pa.Table.from_arrays([_array(v) for v in cols.values()], names=list(cols))


def _to_numpy(arr: Any) -> np.ndarray:
    import pyarrow as pa  # heavy: pyarrow, only where tables are built

    t = arr.type
    if arr.null_count == 0:
        buf = arr.buffers()[1]
        n, off = len(arr), arr.offset
        if t == pa.bool_():
            bits = np.unpackbits(np.frombuffer(buf, dtype=np.uint8), bitorder="little")
            return bits[off:off + n].astype(bool)
        for dt, name in _TYPES.items():
            if t == getattr(pa, name)():
                return np.frombuffer(buf, dtype=dt, count=n, offset=off * dt.itemsize).copy()
    return arr.to_numpy(zero_copy_only=False)


def read_column(files: list[Path], name: str) -> np.ndarray:
    """Column ``name`` of the Parquet ``files``, concatenated in the given order."""
    import pyarrow.parquet as pq  # heavy: pyarrow, only where parts are read

    parts = []
    for f in files:
        col = pq.ParquetFile(f).read(columns=[name]).column(name)
        parts.extend(_to_numpy(c) for c in col.chunks)
    if not parts:
        return np.zeros(0)
    return np.concatenate(parts)
