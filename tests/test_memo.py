"""The in-process memo of the weight search (gpcpid.gpc.memo): exact keys, and a design built
on a memoised search equal to one searched afresh."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from gpcpid.gpc.autopilot import design_autopilot
from gpcpid.gpc.memo import SEARCHES, Memo, exact_key
from gpcpid.plant import condition


def test_exact_key_is_exact():
    p = condition("high")
    assert exact_key(p) == exact_key(condition("high"))
    assert exact_key(p) != exact_key(dataclasses.replace(p, A1=np.nextafter(p.A1, 1.0)))
    assert exact_key(0.0) != exact_key(-0.0)
    assert exact_key((1, 2)) != exact_key([1, 2]) and exact_key(1) != exact_key(1.0)
    assert exact_key(True) != exact_key(1)
    assert exact_key({"b": 1.5, "a": None}) == exact_key({"a": None, "b": 1.5})
    # what it cannot key exactly makes the call skip the memo
    assert exact_key(np.zeros(3)) is None and exact_key((p, object())) is None
    assert exact_key({1: 2}) is None


def test_memo_is_bounded_and_least_recently_used():
    m = Memo(2)
    m.put("a", 1)
    m.put("b", 2)
    assert m.get("a") == 1  # a is now the most recent
    m.put("c", 3)
    assert m.get("b") is None and m.get("a") == 1 and m.get("c") == 3
    m.put(None, 4)
    assert m.get(None) is None and m.info()["size"] == 2
    m.clear()
    assert m.info() == {"hits": 0, "misses": 0, "size": 0, "maxsize": 2}


@pytest.mark.parametrize("cond", ["middle"])
def test_memoised_design_equals_a_fresh_search(cond):
    SEARCHES.clear()
    fresh = design_autopilot(condition(cond))
    assert SEARCHES.info() == {"hits": 0, "misses": 1, "size": 1, "maxsize": 64}
    again = design_autopilot(condition(cond))
    assert SEARCHES.info()["hits"] == 1
    assert again is not fresh and again.channels is not fresh.channels
    assert fresh.tuning.to_dict() == again.tuning.to_dict()
    for ch in fresh.channels:
        assert fresh.channels[ch].gains == again.channels[ch].gains
    assert fresh.check == again.check
    # another specification is another search
    other = design_autopilot(condition(cond), ms=1.5)
    assert SEARCHES.info()["misses"] == 2
    assert other.tuning.ms <= 1.5 * 1.02 < fresh.tuning.ms
