"""Figure layout (matplotlib, Agg): a figure is panels of series; each is written as PNG, SVG
and the CSV of exactly the data drawn.

Time series are decimated to at most :data:`MAX_POINTS` points (every k-th sample, the same
points in the plot and in the CSV). Horizontal lines (actuator limits, the reference level)
are drawn dashed and listed in the CSV as constant columns; vertical lines (the time-optimal
bound, an event time) dotted, and listed the same way with their x value.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["MAX_POINTS", "Figure", "HLine", "Panel", "Series", "render"]

MAX_POINTS = 4000


@dataclass
class Series:
    """One line (or bar group, ``kind="bar"``) of a panel."""

    label: str
    x: Any
    y: Any
    color: str | None = None
    style: str = "-"
    width: float = 1.2
    kind: str = "line"


@dataclass
class HLine:
    """A horizontal reference line (actuator limit, reference level)."""

    y: float
    label: str
    color: str = "0.35"
    style: str = "--"


@dataclass
class Panel:
    title: str
    xlabel: str
    ylabel: str
    series: list[Series] = field(default_factory=list)
    hlines: list[HLine] = field(default_factory=list)
    vlines: list[tuple[float, str]] = field(default_factory=list)
    logx: bool = False
    logy: bool = False


@dataclass
class Figure:
    """``name`` is the file stem (``figures/<name>.png|svg|csv``); ``paper`` names the paper's
    figure or table it corresponds to."""

    name: str
    title: str
    panels: list[Panel]
    paper: str = ""
    caption: str = ""


def _decimate(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = len(x)
    if n <= MAX_POINTS:
        return x, y
    step = int(np.ceil(n / MAX_POINTS))
    idx = np.arange(0, n, step)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return x[idx], y[idx]


def _prepared(fig: Figure) -> list[list[tuple[Series, np.ndarray, np.ndarray]]]:
    out = []
    for pn in fig.panels:
        rows = []
        for s in pn.series:
            x = np.asarray(s.x, dtype=float) if s.kind != "bar" else np.asarray(s.x)
            y = np.asarray(s.y, dtype=float)
            if s.kind == "line":
                x, y = _decimate(x, y)
            rows.append((s, x, y))
        out.append(rows)
    return out


def _write_csv(path: Path, fig: Figure, prep: list[list[tuple[Series, np.ndarray, np.ndarray]]]
               ) -> None:
    """Wide format (one x column) when every line of the figure shares its x; otherwise long
    format ``panel, series, x, y``. Horizontal lines are constant columns/rows."""
    lines = [(pi, s, x, y) for pi, rows in enumerate(prep) for s, x, y in rows]
    xs = [x for _, s, x, _ in lines if s.kind == "line"]
    shared = (len(xs) == len(lines) and len(xs) > 0
              and all(len(x) == len(xs[0]) and np.array_equal(x, xs[0]) for x in xs))
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        if shared:
            x0 = xs[0]
            cols = [fig.panels[0].xlabel]
            data = [x0]
            for pi, s, _, y in lines:
                cols.append(f"{fig.panels[pi].title}: {s.label}")
                data.append(y)
            for pi, pn in enumerate(fig.panels):
                for h in pn.hlines:
                    cols.append(f"{fig.panels[pi].title}: {h.label}")
                    data.append(np.full(len(x0), h.y))
                for xv, lab in pn.vlines:
                    cols.append(f"{fig.panels[pi].title}: {lab} (x)")
                    data.append(np.full(len(x0), xv))
            w.writerow(cols)
            for row in zip(*data, strict=True):
                w.writerow([f"{v:.8g}" for v in row])
        else:
            w.writerow(["panel", "series", "x", "y"])
            for pi, s, x, y in lines:
                for xv, yv in zip(x, y, strict=True):
                    xs_ = f"{xv:.8g}" if isinstance(xv, (float, np.floating)) else str(xv)
                    w.writerow([fig.panels[pi].title, s.label, xs_, f"{yv:.8g}"])
            for pn in fig.panels:
                for h in pn.hlines:
                    w.writerow([pn.title, h.label, "", f"{h.y:.8g}"])
                for xv, lab in pn.vlines:
                    w.writerow([pn.title, lab, f"{xv:.8g}", ""])


def render(fig: Figure, out_dir: Path) -> dict[str, Path]:
    """Draw ``fig`` and write ``<name>.png``, ``<name>.svg`` and ``<name>.csv`` into ``out_dir``.
    Returns the three paths."""
    import matplotlib  # heavy: matplotlib, only to draw

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    out_dir = Path(out_dir)
    prep = _prepared(fig)
    n = len(fig.panels)
    f, axes = plt.subplots(n, 1, figsize=(8.0, 2.9 * n + 0.6), squeeze=False)
    for ax, pn, rows in zip(axes[:, 0], fig.panels, prep, strict=True):
        bars = [(s, x, y) for s, x, y in rows if s.kind == "bar"]
        if bars:
            cats = list(dict.fromkeys(str(c) for _, x, _ in bars for c in x))
            width = 0.8 / len(bars)
            for j, (s, x, y) in enumerate(bars):
                pos = [cats.index(str(c)) + (j - (len(bars) - 1) / 2) * width for c in x]
                ax.bar(pos, y, width=width, label=s.label, color=s.color)
                for px, py in zip(pos, y, strict=True):
                    ax.annotate(f"{py:.3g}", (px, py), ha="center", va="bottom", fontsize=7)
            ax.set_xticks(range(len(cats)), cats)
        for s, x, y in rows:
            if s.kind == "line":
                ax.plot(x, y, s.style, color=s.color, lw=s.width, label=s.label)
            elif s.kind == "marker":
                ax.plot(x, y, "o", color=s.color, ms=7, label=s.label, zorder=5)
        for h in pn.hlines:
            ax.axhline(h.y, color=h.color, ls=h.style, lw=1.0, label=h.label)
        for xv, lab in pn.vlines:
            ax.axvline(xv, color="0.5", ls=":", lw=1.0, label=lab)
        if pn.logx:
            ax.set_xscale("log")
        if pn.logy:
            ax.set_yscale("log")
        ax.set_title(pn.title, fontsize=10)
        ax.set_xlabel(pn.xlabel)
        ax.set_ylabel(pn.ylabel)
        ax.grid(True, alpha=0.3)
        handles, labels = ax.get_legend_handles_labels()
        if handles:
            uniq = dict(zip(labels, handles, strict=True))
            # a fixed corner: loc="best" scans every point of every line (slow)
            ax.legend(uniq.values(), uniq.keys(), fontsize=7, loc="lower right",
                      framealpha=0.8)
    f.suptitle(fig.title, fontsize=11)
    h = f.get_figheight()
    f.subplots_adjust(left=0.1, right=0.97, top=1 - 0.75 / h, bottom=0.5 / h, hspace=0.55)
    paths = {ext: out_dir / f"{fig.name}.{ext}" for ext in ("png", "svg", "csv")}
    f.savefig(paths["png"], dpi=90)
    f.savefig(paths["svg"])
    plt.close(f)
    _write_csv(paths["csv"], fig, prep)
    return paths
