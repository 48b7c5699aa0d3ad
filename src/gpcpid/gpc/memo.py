"""A bounded in-process memo of the automatic weight search (the bulk of a design's time).

:func:`gpcpid.gpc.autopilot.design_autopilot` with automatic weights spends ~90 % of its time
in :func:`gpcpid.gpc.weights.search_weights` (a few hundred candidate loops screened on the
frequency grid), a pure function of the plant, the reduced channel models and the search's
options. A process that designs the same loop twice (the page redrawing with the same
parameters, a command that designs a point it designed before, a test suite) gets the
search's result from :data:`SEARCHES` instead of searching again; everything after the search
(the channel designs, the exact check against the specification) still runs, so the returned
design is built afresh, never shared.

The key is exact: :func:`exact_key` turns the inputs into nested tuples of type names,
integers, strings and each float's ``float.hex()`` (``0.0`` and ``-0.0`` differ, no rounding);
an input it cannot key exactly (an array, an object of another kind) makes the call skip the
memo. The memo holds at most :data:`MAX_SEARCHES` results (least recently used first out), is
thread-safe, and :meth:`Memo.clear` empties it (what a check that wants the search itself to
run again calls).
"""

from __future__ import annotations

import dataclasses
import threading
from collections import OrderedDict
from typing import Any

__all__ = ["MAX_SEARCHES", "SEARCHES", "Memo", "exact_key"]

MAX_SEARCHES = 64


class _UnkeyableError(Exception):
    pass


def _key(obj: Any) -> Any:
    if obj is None or isinstance(obj, (bool, str)):
        return (type(obj).__name__, obj)
    if isinstance(obj, int):
        return ("int", int(obj))
    if isinstance(obj, float):
        return ("float", obj.hex())
    if isinstance(obj, (tuple, list)):
        return (type(obj).__name__, *(_key(v) for v in obj))
    if isinstance(obj, dict):
        if not all(isinstance(k, str) for k in obj):
            raise _UnkeyableError
        return ("dict", *((k, _key(obj[k])) for k in sorted(obj)))
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        if not type(obj).__dataclass_params__.frozen:  # type: ignore[attr-defined]
            raise _UnkeyableError
        return (type(obj).__module__ + "." + type(obj).__qualname__,
                *((f.name, _key(getattr(obj, f.name))) for f in dataclasses.fields(obj)))
    raise _UnkeyableError


def exact_key(obj: Any) -> tuple[Any, ...] | None:
    """A hashable key equal for two inputs exactly when they are equal field by field and bit
    by bit (frozen dataclasses, tuples, lists, string-keyed dicts, None, bool, int, str,
    float); None when ``obj`` holds anything else (then nothing is memoised)."""
    try:
        return ("key", _key(obj))
    except _UnkeyableError:
        return None


class Memo:
    """A thread-safe least-recently-used map of at most ``maxsize`` entries."""

    def __init__(self, maxsize: int) -> None:
        self.maxsize = maxsize
        self._data: OrderedDict[Any, Any] = OrderedDict()
        self._lock = threading.Lock()
        self.hits = 0
        self.misses = 0

    def get(self, key: Any) -> Any:
        """The value stored under ``key``, or None (a miss; ``key`` None is always one)."""
        with self._lock:
            if key is None or key not in self._data:
                self.misses += 1
                return None
            self._data.move_to_end(key)
            self.hits += 1
            return self._data[key]

    def put(self, key: Any, value: Any) -> None:
        if key is None:
            return
        with self._lock:
            self._data[key] = value
            self._data.move_to_end(key)
            while len(self._data) > self.maxsize:
                self._data.popitem(last=False)

    def clear(self) -> None:
        with self._lock:
            self._data.clear()
            self.hits = 0
            self.misses = 0

    def info(self) -> dict[str, int]:
        with self._lock:
            return {"hits": self.hits, "misses": self.misses, "size": len(self._data),
                    "maxsize": self.maxsize}


SEARCHES = Memo(MAX_SEARCHES)
"""The weight searches of this process (:func:`gpcpid.gpc.autopilot.design_autopilot`)."""
