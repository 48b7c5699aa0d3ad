"""``report.md`` and a self-contained ``report.html`` (figures embedded as base64 PNG data URIs,
no external resources) from the same list of blocks."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
import re
from pathlib import Path
from typing import Any

from gpcpid.report.claims import Claim, ExperimentResult, ResultTable, clean
from gpcpid.report.options import ReproduceOptions

__all__ = ["ASSUMPTIONS_SUMMARY", "claims_table", "fmt", "summary", "write_reports"]

ASSUMPTIONS_SUMMARY = (
    "Design choices of the library (full list: `docs/assumptions.md`): degrees and seconds; "
    "error `e = r - y_m` on the sensor reading, derivative on the measurement; each channel "
    "reduced to `c/(s(s+A2)) e^{-Ls}` with the actuator and sensor lags folded into the dead "
    "time; ZOH at Ts with `h = round(L/Ts)`; GPC state `[e(k-1), e(k), sum e]`, last of the m "
    "moves held; the numerator `b1 z + b2` lumped to `(b1+b2) z` (no ringing pole at "
    "`-b2/b1`); PID gains `Kp = -(K1+K2)`, `Ki = -K3`, `Kd = K1` from `D F^h`; forward-Euler "
    "integral, backward-Euler filtered derivative (tf = 0.01 s); per-channel saturation with "
    "back-calculation anti-windup. Default design (`weights=auto`): the normalised weights "
    "(move weight, integral weight, error-rate weight; the paper gives no Q) with the largest "
    "integral gain subject to a stable loop and `Ms <= 1.6` on the full-order plant with its "
    "exact delay; with two actuators one GPC cost over both inputs (joint allocation, each "
    "move in units of its actuator's authority), one shared integral held by the fin (what "
    "its saturation cuts off goes to the thruster), set-point weight 0 on the integral "
    "holder, and a reference model: the PIDs see a time-optimal, acceleration-bounded "
    "trajectory towards the step (half the actuators' authority, smoothed at half the loop "
    "crossover), while every metric is measured against the raw step. `weights=manual`: the "
    "previous defaults `Q = kappa/(b1+b2)^2 diag(0, 1, q_integral)`, kappa = q_integral = "
    "1e-5, R per condition from the paper's Tables 3-4, in the paper's literal loop (two "
    "SISO designs summed, separate integrals, no reference model, set-point weight 1). "
    "The ZN-PID sees the raw step (textbook); the sensitivity tables also run it with the "
    "GPC-PID's reference model. The simulator runs the full 8-state plant (one rigid body, "
    "two second-order actuators with their exact transport delays, second-order sensor), "
    "exactly discretised by ZOH at the controller's samples."
)


def fmt(v: Any) -> str:
    """Compact text of a value for tables."""
    v = clean(v)
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.5g}"
    if isinstance(v, dict):
        return ", ".join(f"{k}={fmt(x)}" for k, x in v.items())
    if isinstance(v, list):
        return "[" + ", ".join(fmt(x) for x in v) + "]"
    return str(v)


def _holds_text(h: bool | None) -> str:
    return {True: "holds", False: "does not hold", None: "not checkable"}[h]


def claims_table(claims: list[Claim]) -> ResultTable:
    """One row per claim: id, claim, paper, measured (the paper's keys first), holds, note."""
    rows = []
    for c in claims:
        keys = list(c.paper)
        meas = {k: c.measured.get(k) for k in keys}
        rows.append((c.id, c.claim, fmt(c.paper) or "-", fmt(meas) or fmt(c.measured),
                     _holds_text(c.holds), c.note))
    return ResultTable("Claims: the paper's numbers beside ours (same keys), and whether the claim "
                 "holds", ("id", "claim", "paper", "measured", "holds", "note"), tuple(rows))


def summary(claims: list[Claim]) -> list[str]:
    """Plain-language findings: which claims hold under the defaults, and which flip under
    another reading of an open point (from ``measured["holds_by_<option>"]``)."""
    held = [c.id for c in claims if c.holds is True]
    failed = [c.id for c in claims if c.holds is False]
    out = [f"Under the default choices {len(held)} of {len(claims)} claims hold"
           + (f" ({', '.join(held)})" if held else "")
           + (f"; {', '.join(failed)} do not" if failed else "") + "."]
    flips = []
    for c in claims:
        for k, v in c.measured.items():
            if not (k.startswith("holds_by_") and isinstance(v, dict)):
                continue
            other = [f"{k[len('holds_by_'):]}={mode}" for mode, h in v.items()
                     if h is not None and h != c.holds]
            if other:
                flips.append(f"{c.id} {'fails' if c.holds else 'holds'} with "
                             + " or ".join(other))
    if flips:
        out.append("Sensitivity to the open points (one changed at a time): "
                   + "; ".join(flips) + ". Everything else keeps its verdict.")
    return out


def _options_table(opt: ReproduceOptions) -> ResultTable:
    doc = ReproduceOptions.__doc__ or ""
    rows = []
    for f in dataclasses.fields(opt):
        rows.append((f.name, fmt(getattr(opt, f.name)), _field_doc(doc, f.name)))
    return ResultTable("Options used (`ReproduceOptions`; every open point of the paper)",
                 ("option", "value", "meaning"), tuple(rows))


def _field_doc(doc: str, name: str) -> str:
    lines = doc.splitlines()
    for i, ln in enumerate(lines):
        s = ln.strip()
        head = s.split(":")[0]
        if name in [h.strip() for h in head.split(",")] and ":" in s:
            body = []
            for nxt in lines[i + 1:]:
                if not nxt.startswith(" " * 8) or not nxt.strip():
                    break
                body.append(nxt.strip())
            return " ".join(body).replace("``", "`")
    return ""


# ---------------------------------------------------------------------------------------
# blocks -> markdown / html


def _md_cell(x: Any) -> str:
    return (x if isinstance(x, str) else fmt(x)).replace("|", "\\|").replace("\n", " ")


def _md_table(t: ResultTable) -> str:
    out = [f"*{t.caption}*", "", "| " + " | ".join(t.header) + " |",
           "|" + "---|" * len(t.header)]
    for r in t.rows:
        out.append("| " + " | ".join(_md_cell(x) for x in r) + " |")
    return "\n".join(out) + "\n"


def _html_table(t: ResultTable) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    body = "".join("<tr>" + "".join(
        f"<td>{html.escape(x if isinstance(x, str) else fmt(x))}</td>" for x in r) + "</tr>"
        for r in t.rows)
    return (f"<table><caption>{html.escape(t.caption)}</caption><thead><tr>{head}</tr></thead>"
            f"<tbody>{body}</tbody></table>")


_CSS = """
body{font-family:system-ui,-apple-system,Segoe UI,Helvetica,Arial,sans-serif;max-width:1100px;
margin:2em auto;padding:0 1em;color:#222;line-height:1.45}
table{border-collapse:collapse;margin:1em 0;font-size:0.85em}
td,th{border:1px solid #bbb;padding:3px 6px;vertical-align:top;text-align:left}
th{background:#eee} caption{caption-side:top;text-align:left;font-style:italic;padding:4px 0}
img{max-width:100%;border:1px solid #ddd} figure{margin:1.2em 0}
figcaption{font-size:0.85em;color:#444} code{background:#f4f4f4;padding:0 3px}
.holds{color:#060;font-weight:bold}.nothold{color:#a00;font-weight:bold}
"""


def write_reports(out: Path, claims: list[Claim], results: list[ExperimentResult],
                  opt: ReproduceOptions, meta: dict[str, Any]) -> None:
    """Write ``out/report.md`` and ``out/report.html``; figures must already be in
    ``out/figures``."""
    out = Path(out)
    blocks: list[tuple[str, Any]] = [
        ("h1", "gpcpid reproduce: GPC-based PID roll autopilot with two actuators"),
        ("p", "Reproduction of the experiments E1-E8 of *GPC based PID control of the roll "
              "channel of flying vehicle with two actuators* (section 4). Every number below is "
              "measured by this run; the paper's numbers stand beside ours under the same "
              "names. Where a claim does not hold under this faithful implementation, the "
              "table says so and the note says why. Nothing was tuned to make a claim hold: "
              "the GPC-PID is the library's default design (`gpcpid design`: automatic weights "
              "from the Ms target, joint allocation, shared integral on the fin, reference "
              "model), the ZN-PID the textbook ultimate-gain table. Every comparison table "
              "shows each controller's Ms, Mt and margins on the same full-order loop beside "
              "its results."),
        ("p", "Reference model: the GPC-PID's PIDs do not see the raw 20 deg step but the "
              "trajectory of a time-optimal, acceleration-bounded second-order model driven "
              "towards it (acceleration bound half the rigid body's acceleration with the "
              "actuators in use at their limits, smoothed by a critically damped filter at "
              "half the loop's crossover; `gpcpid.control.reference_model`). Every metric (IAE, "
              "overshoot, settling, variance) is measured against the raw step. The ZN-PID is "
              "shown textbook, on the raw step, and, in each comparison's sensitivity table, "
              "with the same reference model (`zn_reference_model=true`), so the comparison "
              "can be read both ways. The vertical line in the E2 and E5 figures is the "
              "time-optimal bound: the least time any controller needs to turn the roll 20 deg "
              "and stop with both actuators at their limits."),
        ("p", f"Run: {meta.get('command', '')} - {meta.get('runtime_s', 0):.1f} s wall time, "
              f"gpcpid {meta.get('version', '')}, {meta.get('when', '')}."),
        ("h2", "Summary"),
        *[("p", x) for x in summary(claims)],
        ("h2", "Claims"),
        ("table", claims_table(claims)),
    ]
    for r in results:
        blocks.append(("h2", f"{r.id}: {r.title}"))
        if r.text:
            blocks.append(("p", r.text))
        for t in r.tables:
            blocks.append(("table", t))
        for f in r.figures:
            blocks.append(("fig", f))
    blocks += [("h2", "Assumptions"), ("p", ASSUMPTIONS_SUMMARY),
               ("table", _options_table(opt)),
               ("p", "Data: `claims.json` (the claims above), `figures/*.csv` (the data behind "
                     "every figure, decimated exactly as plotted), `figures/*.svg` and "
                     "`figures/*.png`.")]

    md: list[str] = []
    ht: list[str] = []
    for kind, b in blocks:
        if kind in ("h1", "h2"):
            lvl = int(kind[1])
            md.append("#" * lvl + " " + b + "\n")
            ht.append(f"<h{lvl}>{html.escape(b)}</h{lvl}>")
        elif kind == "p":
            md.append(b + "\n")
            ht.append(f"<p>{_inline(b)}</p>")
        elif kind == "table":
            md.append(_md_table(b))
            ht.append(_html_table(b))
        elif kind == "fig":
            cap = f"**{b.name}** ({b.paper}): {b.caption}" if b.paper else \
                f"**{b.name}**: {b.caption}"
            md.append(f"![{b.title}](figures/{b.name}.png)\n\n{cap} "
                      f"[svg](figures/{b.name}.svg), [csv](figures/{b.name}.csv)\n")
            png = (out / "figures" / f"{b.name}.png").read_bytes()
            uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
            ht.append(f"<figure><img alt=\"{html.escape(b.title)}\" src=\"{uri}\">"
                      f"<figcaption>{_inline(cap)}</figcaption></figure>")
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    doc = ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
           "<title>gpcpid reproduce</title><style>" + _CSS + "</style></head><body>"
           + "\n".join(ht) + "<script type=\"application/json\" id=\"claims\">"
           + html.escape(json.dumps([c.to_dict() for c in claims]), quote=False)
           + "</script></body></html>\n")
    (out / "report.html").write_text(doc, encoding="utf-8")


def _inline(text: str) -> str:
    """Minimal inline markdown for HTML: `code`, **bold**, *italic*."""
    out = []
    for i, part in enumerate(text.split("`")):
        s = html.escape(part)
        if i % 2:  # inside a code span: literal
            out.append(f"<code>{s}</code>")
            continue
        s = re.sub(r"\*\*([^*]+)\*\*", r"<b>\1</b>", s)
        out.append(re.sub(r"(?<![\w*])\*([^*\s][^*]*)\*(?![\w*])", r"<i>\1</i>", s))
    return "".join(out)
