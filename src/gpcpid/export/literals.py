"""C literals of the export: numbers that read back exactly, identifiers, comments, tables."""

from __future__ import annotations

import math
import re
import textwrap
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from gpcpid.control.pid import ANTI_WINDUP_MODES
from gpcpid.errors import InputError

__all__ = ["axis_literal", "c_identifier", "c_number", "c_real", "comment_block",
           "double_array", "params_initializer", "table_literal"]


def c_number(x: float) -> str:
    """A C literal that reads back as exactly ``x`` (shortest round-trip repr)."""
    x = float(x)
    if math.isnan(x):
        raise InputError("export", "a parameter is NaN")
    if math.isinf(x):
        return "INFINITY" if x > 0 else "-INFINITY"
    return repr(x)


def c_real(x: float) -> str:
    """A ``gpcpid_real`` literal: the exact double, converted explicitly (``GPCPID_C``) so that
    a single-precision build rounds it once and says so (no -Wfloat-conversion)."""
    return f"GPCPID_C({c_number(x)})"


def c_identifier(name: str) -> str:
    """``name`` as a lower-case C identifier (other characters become ``_``)."""
    s = re.sub(r"[^0-9A-Za-z_]", "_", name).lower() or "v"
    return ("v_" + s) if s[0].isdigit() else s


def comment_block(lines: Sequence[str]) -> str:
    """A ``/* ... */`` block of ``lines``, wrapped at 92 columns; user text can neither end the
    comment nor leave ASCII nor form a trigraph."""
    out = ["/*"]
    for ln in lines:
        # user text (paths, flag values) may not end the comment or leave ASCII
        ln = (ln.replace("/*", "/ *").replace("*/", "* /").encode("ascii", "replace")
              .decode("ascii"))
        ln = re.sub(r"\?(?=\?)", "? ", ln)  # and no trigraph (??/ and the like)
        ind = " " * (len(ln) - len(ln.lstrip()))
        for piece in (textwrap.wrap(ln, 92, initial_indent="", subsequent_indent=ind + "  ",
                                    break_long_words=False, break_on_hyphens=False)
                      or [""]):
            out.append((" * " + piece).rstrip())
    out.append(" */")
    return "\n".join(out)


def double_array(name: str, v: np.ndarray, size: str) -> str:
    """``static const double name[size] = {...};`` of the exact values ``v``."""
    vals = [c_number(x) for x in v]
    lines, cur = [], "   "
    for i, x in enumerate(vals):
        piece = " " + x + ("," if i < len(vals) - 1 else "")
        if len(cur) + len(piece) > 96:
            lines.append(cur)
            cur = "   "
        cur += piece
    lines.append(cur)
    return f"static const double {name}[{size}] = {{\n" + "\n".join(lines) + "\n};"


def table_literal(name: str, tab: np.ndarray) -> str:
    """A gain table ``static const gpcpid_real name[GPCPID_SCHED_NY][GPCPID_SCHED_NX]``."""
    rows = []
    for row in tab:
        vals = [c_real(v) for v in row]
        chunks, cur = [], "        "
        for i, v in enumerate(vals):
            piece = v + ("," if i < len(vals) - 1 else "")
            if len(cur) + len(piece) + 1 > 96:
                chunks.append(cur.rstrip())
                cur = "        "
            cur += piece + " "
        chunks.append(cur.rstrip())
        rows.append("    {\n" + "\n".join(chunks) + "\n    }")
    return (f"static const gpcpid_real {name}[GPCPID_SCHED_NY][GPCPID_SCHED_NX] = {{\n"
            + ",\n".join(rows) + "\n};")


def axis_literal(name: str, g: np.ndarray, macro: str) -> str:
    """A grid axis ``static const gpcpid_real name[macro]``."""
    return (f"static const gpcpid_real {name}[{macro}] = {{"
            + ", ".join(c_real(v) for v in g) + "};")


def params_initializer(rec: Mapping[str, Any]) -> str:
    """The ``gpcpid_pid_params`` initialiser of one channel's record, one commented field a
    line."""
    names = ("kp", "ki", "kd", "tf", "ts", "b", "u_min", "u_max", "tt", "rate", "post",
             "overflow")
    keys = ("kp", "ki", "kd", "tf", "Ts", "b", "u_min", "u_max", "tt", "rate", "post",
            "overflow")
    aw = ANTI_WINDUP_MODES[rec["anti_windup"]]
    derr = 1 if rec["derivative_on"] == "error" else 0
    items = [(c_real(rec[k]), n) for k, n in zip(keys, names, strict=True)]
    items += [(str(aw), f"anti_windup ({rec['anti_windup']})"),
              (str(derr), f"derivative_on_error ({rec['derivative_on']})")]
    last = len(items) - 1
    body = "\n".join(f"    {v + (',' if i < last else ''):<34} /* {n} */"
                     for i, (v, n) in enumerate(items))
    return "{\n" + body + "\n}"
