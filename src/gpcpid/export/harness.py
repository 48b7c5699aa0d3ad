"""The replay harness: writing an export, compiling it with the system C compiler, running the
harness on a trace and comparing its commands with the Python reference and the simulator."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from gpcpid.errors import InputError
from gpcpid.export.artifact import CExport
from gpcpid.export.replay import compare_commands, read_trace
from gpcpid.files.outputs import staged_dir
from gpcpid.plant.roll import CHANNELS

__all__ = ["STRICT_CFLAGS", "TOLERANCE", "compile_replay", "run_replay", "verify_export",
           "write_export", "write_verified_export"]

STRICT_CFLAGS = ("-std=c99", "-Wall", "-Wextra", "-Werror", "-pedantic", "-O2",
                 "-ffp-contract=off")
TOLERANCE = 1e-12


def write_export(export: CExport, out: str | Path) -> Path:
    """Write the export's files into ``out`` under the project's output rule
    (:mod:`gpcpid.files.outputs`: staged beside it and swapped in whole, under the output lock; an
    existing ``out`` may hold only a previous export, so no other ``.c`` file compiles with
    it). Raises :class:`InputError` before writing anything otherwise."""
    with staged_dir(out, "export") as tmp:
        for name, text in export.files.items():
            (tmp / name).write_text(text, encoding="ascii")
    return Path(out)


def write_verified_export(export: CExport, out: str | Path, trace: str | Path, *,
                          cc: str = "cc", tol: float = TOLERANCE) -> dict[str, Any]:
    """:func:`write_export` and :func:`verify_export` in one staged step: the files are
    written into the temporary directory beside ``out`` and verified there, so an error of the
    verification (a truncated trace, a missing compiler) leaves ``out`` as it was; ``out`` is
    locked from the first file to the end of the replay. Returns the verification's report
    (the files are published whether the commands agree or not: ``report["ok"]``)."""
    with staged_dir(out, "export") as tmp:
        for name, text in export.files.items():
            (tmp / name).write_text(text, encoding="ascii")
        return verify_export(export, tmp, trace, cc=cc, tol=tol)


def compile_replay(src_dir: str | Path, exe: str | Path, *, cc: str = "cc",
                   cflags: Sequence[str] = STRICT_CFLAGS, defines: Sequence[str] = (),
                   timeout: float = 120.0) -> Path:
    """Compile every ``.c`` in ``src_dir`` into the program ``exe``
    (``cc CFLAGS DEFINES src_dir/*.c -lm -o exe``); raises :class:`InputError` (field
    ``--cc``) if the compiler is missing or fails (first line of its diagnostics)."""
    srcs = sorted(str(p) for p in Path(src_dir).glob("*.c"))
    if not srcs:
        raise InputError("export", "no .c files in the folder", str(src_dir))
    path = shutil.which(cc)
    if path is None:
        raise InputError("--cc", "C compiler not found", cc)
    cmd = [path, *cflags, *defines, *srcs, "-lm", "-o", str(exe)]
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise InputError("--cc", f"could not run the C compiler ({err.__class__.__name__})",
                         cc) from None
    if p.returncode != 0:
        first = next((ln for ln in (p.stderr + p.stdout).splitlines() if ln.strip()), "")
        raise InputError("--cc", f"compilation failed: {first.strip()[:300]}", cc)
    return Path(exe)


def run_replay(exe: str | Path, trace: str | Path, out_csv: str | Path, *,
               y0: float | None = None, timeout: float = 300.0) -> dict[str, np.ndarray]:
    """Run the compiled harness on ``trace`` and read its output (``t, u_fin, u_thruster``)."""
    import pandas as pd  # heavy: pandas, only to read the harness's output

    cmd = [str(exe), str(trace), str(out_csv)] + ([repr(float(y0))] if y0 is not None else [])
    try:
        p = subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)
    except (OSError, subprocess.TimeoutExpired) as err:
        raise InputError("replay", f"could not run the harness ({err.__class__.__name__})",
                         str(exe)) from None
    if p.returncode != 0:
        msg = (p.stderr.strip().splitlines() or [f"exit code {p.returncode}"])[-1]
        raise InputError("replay", msg.replace("replay: error: ", ""), str(trace))
    df = pd.read_csv(out_csv)
    return {c: np.asarray(df[c], dtype=float) for c in ("t", "u_fin", "u_thruster")}


def verify_export(export: CExport, src_dir: str | Path, trace: str | Path, *, cc: str = "cc",
                  tol: float = TOLERANCE, y0: float | None = None) -> dict[str, Any]:
    """Compile ``src_dir`` (strict flags), replay ``trace`` and compare.

    Returns ``{"ok", "samples", "python": {...}, "trace": {...} or None}``: the differences
    (:func:`~gpcpid.export.replay.compare_commands`) of the C commands from the Python
    reference replay (strict IEEE; must agree to ``tol`` relative, sample by sample) and, when
    the trace has them (a design's ``gpcpid simulate`` trace, a schedule's ``gpcpid fly``
    trace), from the trace's own ``u_fin``/``u_thruster`` (``u_thruster_command`` when the
    trace has it: an on/off thruster, whose modulator is not part of the export) -- the
    simulator kernel, which may fuse multiply-adds: must agree to ``tol`` relative to each
    channel's command range."""
    tr = read_trace(trace, export.trace_columns)
    with tempfile.TemporaryDirectory(prefix="gpcpid-verify-") as td:
        exe = compile_replay(src_dir, Path(td) / "replay", cc=cc)
        c = run_replay(exe, trace, Path(td) / "out.csv", y0=y0)
    if c["u_fin"].size != tr["t"].size:
        raise InputError("replay", "harness wrote a different number of rows",
                         (c["u_fin"].size, tr["t"].size))
    ref = export.reference(tr, y0)
    out: dict[str, Any] = {"samples": int(tr["t"].size), "tolerance": tol}
    ok = True
    py = {}
    for i, ch in enumerate(CHANNELS):
        d = compare_commands(c[f"u_{ch}"], ref[i])
        py[ch] = d
        ok &= d["max_rel"] <= tol and d["nonfinite_mismatch"] == 0
    out["python"] = py
    out["trace"] = None
    # with an on/off thruster (simulate thruster="pwpf") u_thruster is the valve and
    # u_thruster_command the autopilot's command before the modulator: compare with that
    col = {"fin": "u_fin", "thruster": ("u_thruster_command" if "u_thruster_command" in tr
                                        else "u_thruster")}
    out["trace_columns"] = col
    # a design's trace (gpcpid simulate) or a schedule's (gpcpid fly) with its own commands
    if all(col[ch] in tr for ch in CHANNELS):
        tq = {}
        for ch in CHANNELS:
            d = compare_commands(c[f"u_{ch}"], tr[col[ch]])
            tq[ch] = d
            ok &= d["max_rel_range"] <= tol and d["nonfinite_mismatch"] == 0
        out["trace"] = tq
    out["ok"] = bool(ok)
    return out
