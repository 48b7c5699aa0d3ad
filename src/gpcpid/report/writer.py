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

__all__ = ["ASSUMPTIONS_SUMMARY", "CLAIMS_HEADER", "claim_blocks", "claims_table", "fmt",
           "measured_table", "note_sentences", "paper_table", "summary", "write_reports"]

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


#: the columns of the report's claims table
CLAIMS_HEADER = ("id", "claim", "paper", "measured", "verdict", "reason")


def claims_table(claims: list[Claim]) -> ResultTable:
    """One row per claim: id, claim, the paper's numbers, ours under the same keys, the verdict
    and its one-line reason (the numbers and the discussion are in the claim's section)."""
    rows = []
    for c in claims:
        meas = {k: c.measured.get(k) for k in c.paper}
        rows.append((c.id, c.claim, fmt(c.paper) or "-", fmt(meas) or "-",
                     _holds_text(c.holds), c.one_line_reason()))
    return ResultTable("Claims: the paper's numbers beside ours (same keys), the verdict and "
                       "why; the numbers behind each are in its section below",
                       CLAIMS_HEADER, tuple(rows))


def paper_table(c: Claim) -> ResultTable:
    """The claim's numbers: each of the paper's keys, the paper's value and ours."""
    rows = tuple((k, fmt(v), fmt(c.measured.get(k))) for k, v in c.paper.items())
    return ResultTable(f"{c.id}: the paper against this run", ("quantity", "paper", "measured"),
                       rows)


def measured_table(c: Claim) -> ResultTable:
    """Every other number the claim measured (``claims.json``'s ``measured``), one per row."""
    rows = tuple((k, fmt(v)) for k, v in c.measured.items() if k not in c.paper)
    return ResultTable(f"{c.id}: every measured value (claims.json)", ("quantity", "value"), rows)


def note_sentences(note: str) -> list[str]:
    """The note cut into its sentences (for a list instead of one long paragraph)."""
    parts = re.split(r"(?<=[.!?])\s+(?=[A-Z(])", " ".join(note.split()))
    return [p for p in parts if p]


def claim_blocks(r: ExperimentResult) -> list[tuple[str, Any]]:
    """One experiment's section: the claim and its verdict, the paper's numbers beside the
    first figure, the discussion as a list, the experiment's tables and figures, and every
    measured value (collapsed in the HTML)."""
    c = r.claim
    out: list[tuple[str, Any]] = [
        ("h2", f"{r.id}: {r.title}"),
        ("p", f"**Claim.** {c.claim} **Verdict: {_holds_text(c.holds)}**: "
              f"{c.one_line_reason()}."),
    ]
    if r.text:
        out.append(("p", r.text))
    figs = list(r.figures)
    pt = paper_table(c)
    if figs and pt.rows:
        out.append(("figtable", (figs.pop(0), pt)))
    elif pt.rows:
        out.append(("table", pt))
    out.append(("ul", note_sentences(c.note)))
    out += [("table", t) for t in r.tables]
    out += [("fig", f) for f in figs]
    mt = measured_table(c)
    if mt.rows:
        out.append(("details", mt))
    return out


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


_VERDICT_CLASS = {"holds": "holds", "does not hold": "nothold"}


def _html_cell(x: Any, col: str) -> str:
    text = x if isinstance(x, str) else fmt(x)
    cls = _VERDICT_CLASS.get(text) if col == "verdict" else None
    return (f"<td class=\"{cls}\">" if cls else "<td>") + html.escape(text) + "</td>"


def _html_table(t: ResultTable) -> str:
    head = "".join(f"<th>{html.escape(h)}</th>" for h in t.header)
    body = "".join("<tr>" + "".join(_html_cell(x, col) for x, col in zip(r, t.header,
                                                                          strict=False))
                   + "</tr>" for r in t.rows)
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
.side{display:flex;gap:1.2em;align-items:flex-start;flex-wrap:wrap}
.side .fig{flex:2 1 520px}.side .tab{flex:1 1 260px}
ul.note{font-size:0.92em} ul.note li{margin:0.2em 0}
details{margin:0.8em 0} summary{cursor:pointer;color:#333}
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
              "table says so and why in one line; each claim's section below gives its numbers, "
              "figures and the full discussion. Nothing was tuned to make a claim hold: "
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
        blocks += claim_blocks(r)
    blocks += [("h2", "Assumptions"), ("p", ASSUMPTIONS_SUMMARY),
               ("table", _options_table(opt)),
               ("p", "Data: `claims.json` (the claims above), `figures/*.csv` (the data behind "
                     "every figure, decimated exactly as plotted), `figures/*.svg` and "
                     "`figures/*.png`.")]

    md, ht = _render(blocks, out)
    (out / "report.md").write_text("\n".join(md), encoding="utf-8")
    doc = ("<!DOCTYPE html><html lang=\"en\"><head><meta charset=\"utf-8\">"
           "<title>gpcpid reproduce</title><style>" + _CSS + "</style></head><body>"
           + "\n".join(ht) + "<script type=\"application/json\" id=\"claims\">"
           + html.escape(json.dumps([c.to_dict() for c in claims]), quote=False)
           + "</script></body></html>\n")
    (out / "report.html").write_text(doc, encoding="utf-8")


def _figure(out: Path, b: Any) -> tuple[str, str]:
    cap = f"**{b.name}** ({b.paper}): {b.caption}" if b.paper else f"**{b.name}**: {b.caption}"
    md = (f"![{b.title}](figures/{b.name}.png)\n\n{cap} "
          f"[svg](figures/{b.name}.svg), [csv](figures/{b.name}.csv)\n")
    png = (out / "figures" / f"{b.name}.png").read_bytes()
    uri = "data:image/png;base64," + base64.b64encode(png).decode("ascii")
    return md, (f"<figure><img alt=\"{html.escape(b.title)}\" src=\"{uri}\">"
                f"<figcaption>{_inline(cap)}</figcaption></figure>")


def _render(blocks: list[tuple[str, Any]], out: Path) -> tuple[list[str], list[str]]:
    """The blocks as markdown and HTML fragments."""
    md: list[str] = []
    ht: list[str] = []
    for kind, b in blocks:
        if kind in ("h1", "h2"):
            lvl = int(kind[1])
            md.append("#" * lvl + " " + b + "\n")
            ht.append(f"<h{lvl} id=\"{_anchor(b)}\">{html.escape(b)}</h{lvl}>")
        elif kind == "p":
            md.append(b + "\n")
            ht.append(f"<p>{_inline(b)}</p>")
        elif kind == "ul":
            md.append("\n".join(f"- {x}" for x in b) + "\n")
            ht.append("<ul class=\"note\">" + "".join(f"<li>{_inline(x)}</li>" for x in b)
                      + "</ul>")
        elif kind == "table":
            md.append(_md_table(b))
            ht.append(_html_table(b))
        elif kind == "details":
            md.append(_md_table(b))
            ht.append(f"<details><summary>{html.escape(b.caption)}</summary>"
                      f"{_html_table(b)}</details>")
        elif kind == "figtable":
            fig, tab = b
            fmd, fht = _figure(out, fig)
            md += [_md_table(tab), fmd]
            ht.append(f"<div class=\"side\"><div class=\"fig\">{fht}</div>"
                      f"<div class=\"tab\">{_html_table(tab)}</div></div>")
        elif kind == "fig":
            fmd, fht = _figure(out, b)
            md.append(fmd)
            ht.append(fht)
    return md, ht


def _anchor(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", text.lower()).strip("-")[:40]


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
