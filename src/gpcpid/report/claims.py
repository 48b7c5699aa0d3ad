"""The claims schema: one entry per experiment, the paper's numbers beside ours.

``claims.json`` is a list of objects with exactly the keys of :data:`CLAIM_KEYS`:

* ``id``: experiment id (``"E1"`` ... ``"E8"``);
* ``claim``: what the paper claims, in one sentence;
* ``paper``: the paper's numbers or qualitative statements (``{}`` where it gives none);
* ``measured``: ours, under the same key names as ``paper`` (plus further keys of ours);
* ``holds``: ``true``/``false``, or ``null`` when the paper gives nothing checkable;
* ``note``: why it holds or not, and what was chosen (the full discussion);
* ``reason``: the verdict's reason in one line (under :data:`REASON_CHARS` characters; the
  report's claims table shows it, the note moves to the claim's own section).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from typing import Any

from gpcpid.files.jsonio import jsonable

__all__ = ["CLAIM_KEYS", "REASON_CHARS", "Claim", "ExperimentResult", "NotApplicable",
           "ResultTable", "clean", "write_claims"]

CLAIM_KEYS = ("id", "claim", "paper", "measured", "holds", "note", "reason")
REASON_CHARS = 200
"""The longest one-line ``reason`` of a claim."""


def clean(x: Any) -> Any:
    """JSON-safe copy: numpy scalars to Python, non-finite floats to ``None``, floats rounded to
    6 significant digits."""
    return jsonable(x, digits=6)


class NotApplicable(Exception):  # noqa: N818 (a verdict, not an error)
    """Raised by an experiment for an option value under which it has no meaning (the
    sensitivity table then says "not applicable" and why)."""


@dataclass(frozen=True)
class Claim:
    """One experiment's claim, checked."""

    id: str
    claim: str
    paper: dict[str, Any]
    measured: dict[str, Any]
    holds: bool | None
    note: str
    reason: str = ""

    def one_line_reason(self) -> str:
        """``reason`` (or, if empty, the note's first sentence) on one line, at most
        :data:`REASON_CHARS` characters."""
        text = " ".join((self.reason or self.note.split(". ")[0]).split())
        return text if len(text) <= REASON_CHARS else text[:REASON_CHARS - 1].rstrip() + "…"

    def to_dict(self) -> dict[str, Any]:
        return {"id": self.id, "claim": self.claim, "paper": clean(self.paper),
                "measured": clean(self.measured),
                "holds": None if self.holds is None else bool(self.holds), "note": self.note,
                "reason": self.one_line_reason()}


@dataclass(frozen=True)
class ResultTable:
    """A small table for the report: caption, header and rows (already formatted or numbers)."""

    caption: str
    header: tuple[str, ...]
    rows: tuple[tuple[Any, ...], ...]


@dataclass
class ExperimentResult:
    """What one experiment produced: its claim, figure names and tables for the report."""

    id: str
    title: str
    claim: Claim
    figures: list[Any] = field(default_factory=list)
    tables: list[ResultTable] = field(default_factory=list)
    text: str = ""


def write_claims(path: Any, claims: list[Claim]) -> None:
    with open(path, "w", encoding="utf-8") as fh:
        json.dump([c.to_dict() for c in claims], fh, indent=2, allow_nan=False)
        fh.write("\n")
