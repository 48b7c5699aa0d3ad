"""``compare.html``: the comparison as a page people read.

* one table per scenario (step, disturbance, noise, the +-30 % plants, Monte Carlo), one row
  per controller, the best value of each column marked (``<td class="best">``: the lowest
  settling time, overshoot, IAE, variance, energy, ``Ms`` and cost, the largest gain margin
  (in magnitude) and phase margin; only finite values compete, and only among loops whose
  linear closed loop is stable when the column is a performance number; a column where every
  row ties has no best);
* each overlay figure (``compare_step.png`` ...) followed by its small multiples: one small
  panel per controller (roll and reference over the commands), on shared axes, where the
  overlay hides the curves under each other.

Self-contained: every figure is inlined as a PNG data URI, no external resource.
"""

from __future__ import annotations

import base64
import html
import io
import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["BETTER", "best_rows", "compare_html", "small_multiples_png"]

#: the direction in which a column is better (columns not listed are not ranked); the gain
#: margin is signed (negative: the gain may fall that far, a conditionally stable loop), so its
#: magnitude counts
BETTER: dict[str, str] = {
    "settling_time": "min", "settling_ratio": "min", "overshoot": "min", "iae": "min",
    "error_variance": "min", "energy_fin": "min", "energy_thruster": "min", "ms": "min",
    "gm_db_loop": "absmax", "pm_deg_loop": "max", "cost_median_us": "min", "cost_p99_us": "min",
}
#: robustness and cost columns: ranked among every loop (the others only among stable loops)
_ANY_LOOP = {"ms", "gm_db_loop", "pm_deg_loop", "cost_median_us", "cost_p99_us"}

_CSS = ("body{font-family:system-ui,sans-serif;margin:2em;max-width:1300px;color:#222}"
        "table{border-collapse:collapse;font-size:12px;margin:0.4em 0 1.4em}"
        "td,th{border:1px solid #ccc;padding:2px 6px;text-align:right}"
        "th{background:#eee} td:first-child{text-align:left}"
        "td.best{background:#d8f0d8;font-weight:bold}"
        "img{max-width:100%} .note{font-size:0.85em;color:#444}")


def _num(v: Any) -> float | None:
    if isinstance(v, bool) or v is None:
        return None
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if math.isfinite(x) else None


def best_rows(rows: Sequence[Mapping[str, Any]], key: str) -> set[int]:
    """Indices of the rows holding the best value of column ``key`` (ties all marked)."""
    how = BETTER.get(key)
    if how is None:
        return set()
    vals = {}
    for i, r in enumerate(rows):
        x = _num(r.get(key))
        st = r.get("stable")
        if x is None or (key not in _ANY_LOOP and st is not None and not bool(st)):
            continue
        vals[i] = abs(x) if how == "absmax" else x
    if not vals:
        return set()
    best = min(vals.values()) if how == "min" else max(vals.values())
    out = {i for i, x in vals.items() if math.isclose(x, best, rel_tol=1e-12, abs_tol=0.0)}
    return out if len(out) < len(vals) or len(vals) == 1 else set()  # all tied: no best


def _table(rows: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]],
           fmt: Any) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for k, h in columns if k != "scenario")
    best = {k: best_rows(rows, k) for k, _ in columns}
    body = []
    for i, r in enumerate(rows):
        cells = []
        for k, _ in columns:
            if k == "scenario":
                continue
            cls = ' class="best" title="best in this scenario"' if i in best[k] else ""
            cells.append(f"<td{cls}>{html.escape(fmt(r.get(k)))}</td>")
        body.append("<tr>" + "".join(cells) + "</tr>")
    return f"<table><thead><tr>{head}</tr></thead><tbody>{''.join(body)}</tbody></table>"


def _png_uri(data: bytes) -> str:
    return "data:image/png;base64," + base64.b64encode(data).decode("ascii")


def small_multiples_png(traces: Mapping[str, np.ndarray], labels: Mapping[str, str],
                        title: str) -> bytes:
    """One small panel per controller (roll and reference above, the fin and thruster commands
    below), every panel on the same axes; ``traces["t"]`` the time axis, every other entry a
    controller's traces (columns reference, roll, ..., u_fin at 4, u_thruster at 5)."""
    # heavy: matplotlib (~0.3 s), only when a figure is drawn
    from matplotlib.figure import Figure

    names = [k for k in traces if k != "t"]
    t = traces["t"]
    ncol = min(4, max(1, len(names)))
    nrow = math.ceil(len(names) / ncol)
    fig = Figure(figsize=(3.3 * ncol, 3.6 * nrow))
    grid = fig.add_gridspec(2 * nrow, ncol, height_ratios=[3, 2] * nrow, hspace=0.15,
                            wspace=0.25)
    top = [float(np.nanmax(traces[n][:, [0, 1]])) for n in names]
    bot = [float(np.nanmin(traces[n][:, [0, 1]])) for n in names]
    ulim = max(float(np.nanmax(np.abs(traces[n][:, 4:6]))) for n in names) if names else 1.0
    ylo, yhi = min(bot, default=0.0), max(top, default=1.0)
    pad = 0.05 * (yhi - ylo or 1.0)
    for j, n in enumerate(names):
        r, c = divmod(j, ncol)
        tr = traces[n]
        a1 = fig.add_subplot(grid[2 * r, c])
        a2 = fig.add_subplot(grid[2 * r + 1, c], sharex=a1)
        a1.plot(t, tr[:, 0], "k--", lw=0.7)
        a1.plot(t, tr[:, 1], color=f"C{j % 10}", lw=1.0)
        a2.plot(t, tr[:, 4], color="C1", lw=0.7, label="u_fin")
        a2.plot(t, tr[:, 5], color="C2", lw=0.7, label="u_thruster")
        a1.set_ylim(ylo - pad, yhi + pad)
        a2.set_ylim(-1.05 * ulim, 1.05 * ulim)
        a1.set_title(labels.get(n, n), fontsize=9)
        a1.tick_params(labelbottom=False, labelsize=7)
        a2.tick_params(labelsize=7)
        for a in (a1, a2):
            a.grid(True, alpha=0.3)
        if c == 0:
            a1.set_ylabel("roll [deg]", fontsize=8)
            a2.set_ylabel("command [deg]", fontsize=8)
        if j == 0:
            a2.legend(fontsize=6, loc="best")
        if r == nrow - 1:
            a2.set_xlabel("t [s]", fontsize=8)
    fig.suptitle(title, fontsize=11)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=90)
    return buf.getvalue()


def compare_html(rows: Sequence[Mapping[str, Any]], columns: Sequence[tuple[str, str]],
                 figures: Mapping[str, tuple[bytes, Mapping[str, np.ndarray]]],
                 labels: Mapping[str, str], *, title: str, intro: str, fmt: Any) -> str:
    """The page: ``columns`` ``(key, header)`` of the tables, ``figures[name] = (overlay PNG,
    traces)`` for each figure, ``fmt`` the cell formatter of ``compare.md``."""
    scen: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        scen.setdefault(str(r.get("scenario")), []).append(r)
    parts = [f"<h1>{html.escape(title)}</h1><p>{html.escape(intro)}</p>",
             "<p class=\"note\">One table per scenario; the best value of each column is "
             "marked in green (performance columns among the loops whose linear closed loop "
             "is stable; Ms, margins and cost among all).</p>"]
    for s, rs in scen.items():
        parts.append(f"<h2>{html.escape(s)}</h2>{_table(rs, columns, fmt)}")
        notes = sorted({str(r['note']) for r in rs if r.get("note")})
        parts += [f"<p class=\"note\">{html.escape(n)}</p>" for n in notes]
    for name, (png, traces) in figures.items():
        label = name.removeprefix("compare_")
        parts.append(f"<h2>{html.escape(name)}</h2><img alt=\"{html.escape(name)}\" "
                     f"src=\"{_png_uri(png)}\">")
        if sum(1 for k in traces if k != "t") > 1:
            sm = small_multiples_png(traces, labels, f"{label}: one panel per controller")
            parts.append(f"<h3>{html.escape(label)}: one panel per controller</h3>"
                         f"<img class=\"multiples\" alt=\"{html.escape(name)} small multiples\""
                         f" src=\"{_png_uri(sm)}\">")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'><title>gpcpid compare</title>"
            f"<style>{_CSS}</style></head><body>" + "".join(parts) + "</body></html>\n")
