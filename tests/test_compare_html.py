"""``compare.html``: one table per scenario with the best value of each column marked, and one
small panel per controller beside the overlays (the rendering only: compare.csv/md unchanged).
"""

from __future__ import annotations

import math
from html.parser import HTMLParser

import numpy as np

from gpcpid.compare.html_page import BETTER, best_rows, compare_html

COLS = (("controller", "controller"), ("scenario", "scenario"), ("iae", "IAE"),
        ("overshoot", "overshoot [%]"), ("stable", "stable"), ("ms", "Ms"),
        ("gm_db_loop", "GM [dB]"))


def _rows():
    return [
        {"controller": "a", "scenario": "step", "iae": 3.0, "overshoot": 1.0, "stable": True,
         "ms": 1.6, "gm_db_loop": 6.0},
        {"controller": "b", "scenario": "step", "iae": 2.0, "overshoot": math.nan,
         "stable": True, "ms": 1.9, "gm_db_loop": 9.0},
        {"controller": "c", "scenario": "step", "iae": 0.5, "overshoot": 0.0, "stable": False,
         "ms": 9.0, "gm_db_loop": None},
        {"controller": "a", "scenario": "noise", "iae": 5.0, "overshoot": 2.0, "stable": True,
         "ms": 1.6, "gm_db_loop": 6.0},
        {"controller": "b", "scenario": "noise", "iae": 5.0, "overshoot": 3.0, "stable": True,
         "ms": 1.9, "gm_db_loop": 9.0},
    ]


def test_best_rows():
    step = _rows()[:3]
    assert best_rows(step, "iae") == {1}  # c is lower but its loop is unstable
    assert best_rows(step, "overshoot") == {0}  # nan never wins; c unstable
    assert best_rows(step, "ms") == {0}
    assert best_rows(step, "gm_db_loop") == {1}  # larger is better; None skipped
    assert best_rows(step, "controller") == set()
    assert best_rows(_rows()[3:], "iae") == set()  # every row ties: no best
    three = [*_rows()[3:], {**_rows()[3], "iae": 7.0}]
    assert best_rows(three, "iae") == {0, 1}  # ties all marked
    signed = [{"gm_db_loop": -12.0, "stable": True}, {"gm_db_loop": 6.0, "stable": True}]
    assert best_rows(signed, "gm_db_loop") == {0}  # the magnitude of a signed margin
    assert BETTER["pm_deg_loop"] == "max" and BETTER["settling_time"] == "min"


class _Cells(HTMLParser):
    def __init__(self):
        super().__init__()
        self.tables, self.cls, self.text, self.imgs = [], None, None, []

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in ("td", "th"):
            self.cls, self.text = a.get("class"), ""
        elif tag == "img":
            self.imgs.append(a)

    def handle_data(self, data):
        if self.text is not None:
            self.text += data

    def handle_endtag(self, tag):
        if tag in ("td", "th"):
            self.tables[-1][-1].append((self.text, self.cls))
            self.text = None


def _traces(k):
    t = np.linspace(0, 10, 101)
    tr = np.zeros((t.size, 6))
    tr[:, 0] = 20.0
    tr[:, 1] = 20.0 * (1 - np.exp(-t / (1 + k)))
    tr[:, 4] = np.sin(t)
    tr[:, 5] = np.cos(t) * 0.3
    return tr


def test_page_marks_a_best_value_per_column_and_draws_small_multiples():
    from matplotlib.figure import Figure

    buf = __import__("io").BytesIO()
    Figure(figsize=(2, 2)).savefig(buf, format="png")
    figs = {"compare_step": (buf.getvalue(), {"t": np.linspace(0, 10, 101), "a": _traces(0),
                                              "b": _traces(1), "c": _traces(2)})}
    page = compare_html(_rows(), COLS, figs, {"a": "A"}, title="t", intro="i", fmt=str)
    p = _Cells()
    p.feed(page)
    assert len(p.tables) == 2  # one per scenario
    for tab in p.tables:
        head = [h for h, _ in tab[0]]
        assert head == ["controller", "IAE", "overshoot [%]", "stable", "Ms", "GM [dB]"]
        for j, h in enumerate(head):
            marked = [row[j] for row in tab[1:] if row[j][1] == "best"]
            if h in ("IAE", "overshoot [%]", "Ms", "GM [dB]") and len(
                    {row[j][0] for row in tab[1:] if row[j][0] not in ("None", "nan")}) > 1:
                assert marked, (h, tab)  # every ranked column has its best marked
            else:
                assert not marked
    step = p.tables[0]
    assert step[2][1] == ("2.0", "best")  # b's IAE
    # the overlay and one small-multiples image, both inline
    assert [i["alt"] for i in p.imgs] == ["compare_step", "compare_step small multiples"]
    assert all(i["src"].startswith("data:image/png;base64,") for i in p.imgs)
