"""Behaviour snapshot: the package's outputs as bytes, to prove a restructuring changed nothing.

Run it before and after a change and compare the two manifests::

    python benchmarks/snapshot.py --out /tmp/snap_before
    python benchmarks/snapshot.py --out /tmp/snap_after
    python benchmarks/snapshot.py --compare /tmp/snap_before /tmp/snap_after

It drives only the command line (every command, flag and file name is a contract) and the
top-level ``gpcpid`` namespace, so the same script runs on both sides of a move. Recorded:
the designs (JSON) at the three conditions for every actuator set and controller, ``tune``
with every method on six plants, a ``simulate`` trace with noise and disturbances, a 200-run
campaign's Parquet content (column by column, exact bytes of the values), a sweep's schedule,
``reproduce --duration 20`` claims, a ``compare`` table and an exported C file. Fields that are
not ours to fix (wall-clock times, absolute paths, versions, compare's measured cost per
sample) are removed before hashing; each is named in ``VOLATILE`` / ``VOLATILE_COLUMNS``.
"""

from __future__ import annotations

import argparse
import csv
import hashlib
import io
import json
import os
import subprocess
import tempfile
from pathlib import Path

CONDITIONS = ("high", "middle", "low")
ACTUATORS = ("both", "fin", "thruster")
CONTROLLERS = ("gpc-pid", "incremental", "full-gpc", "mpc")
TUNE_METHODS = ("gpc", "zn", "simc", "amigo", "migo")
PLANTS = (
    ("1/(s*(s+0.5))", 0.05, 0.01),
    ("1/(s+1)^3", 0.0, 0.05),
    ("2*(s+0.5)/(s*(s+1)^2)", 0.1, 0.02),
    ("1/((s+1)*(0.2*s+1))", 0.3, 0.05),
    ("(1-0.5*s)/((s+1)^2)", 0.0, 0.05),
    ("1/(s+1)", 1.0, 0.1),
)
# keys whose values are times, paths or versions of the run, not results
VOLATILE = {
    "elapsed_s", "wall_s", "seconds", "time_s_wall", "started", "finished", "created",
    "out", "path", "version", "python", "platform", "hostname", "runtime_s", "timing",
    "duration_wall_s", "code_fingerprint", "fingerprint",
}
# CSV columns that are measured timings (compare.csv: cost per sample), not results
VOLATILE_COLUMNS = ("cost_",)


def _run(args: list[str], cwd: Path) -> subprocess.CompletedProcess[str]:
    env = dict(os.environ, MPLBACKEND="Agg")
    return subprocess.run(
        ["gpcpid", *args],
        cwd=cwd, capture_output=True, text=True, env=env, check=False,
    )


def _scrub(obj: object) -> object:
    if isinstance(obj, dict):
        return {k: _scrub(v) for k, v in obj.items() if k not in VOLATILE}
    if isinstance(obj, list):
        return [_scrub(v) for v in obj]
    return obj


def _json_digest(text: str) -> str:
    data = _scrub(json.loads(text))
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()


def _file_digest(path: Path) -> str:
    if path.suffix == ".json":
        return _json_digest(path.read_text())
    if path.suffix == ".csv":
        rows = list(csv.reader(io.StringIO(path.read_text())))
        if rows and any(c.startswith(VOLATILE_COLUMNS) for c in rows[0]):
            keep = [i for i, c in enumerate(rows[0]) if not c.startswith(VOLATILE_COLUMNS)]
            text = "\n".join(",".join(r[i] for i in keep if i < len(r)) for r in rows)
            return hashlib.sha256(text.encode()).hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _parquet_digest(path: Path) -> str:
    import pyarrow.parquet as pq  # only for the campaign entry

    table = pq.read_table(path)
    table = table.sort_by([(n, "ascending") for n in ("run",) if n in table.column_names])
    h = hashlib.sha256()
    for name in sorted(table.column_names):
        col = table.column(name).combine_chunks()
        h.update(name.encode())
        h.update(str(col.type).encode())
        h.update(json.dumps(col.to_pylist(), default=str).encode())
    return h.hexdigest()


def collect(work: Path) -> dict[str, str]:
    out: dict[str, str] = {}

    def record(name: str, res: subprocess.CompletedProcess[str]) -> None:
        out[f"{name}:rc"] = str(res.returncode)
        text = res.stdout
        try:
            out[name] = _json_digest(text)
        except (json.JSONDecodeError, ValueError):
            out[name] = hashlib.sha256(text.encode()).hexdigest()
        if res.returncode != 0:
            out[f"{name}:stderr"] = res.stderr.strip()[-300:]

    for cond in CONDITIONS:
        for act in ACTUATORS:
            record(f"design/{cond}/{act}", _run(
                ["design", "--condition", cond, "--actuators", act, "--json"], work))
        for ctl in CONTROLLERS[1:]:
            record(f"design/{cond}/both/{ctl}", _run(
                ["design", "--condition", cond, "--controller", ctl, "--json"], work))
        record(f"design/{cond}/manual", _run(
            ["design", "--condition", cond, "--weights", "manual", "--json"], work))
    for i, (tf, delay, ts) in enumerate(PLANTS):
        for method in TUNE_METHODS:
            record(f"tune/{i}/{method}", _run(
                ["tune", "--tf", tf, "--delay", str(delay), "--ts", str(ts), "--method", method,
                 "--json"], work))

    def files(name: str, args: list[str], d: str, pattern: tuple[str, ...]) -> None:
        res = _run([*args, "--out", d], work)
        out[f"{name}:rc"] = str(res.returncode)
        if res.returncode != 0:
            out[f"{name}:stderr"] = res.stderr.strip()[-300:]
            return
        for p in sorted((work / d).rglob("*")):
            if p.is_file() and p.suffix in pattern:
                out[f"{name}/{p.relative_to(work / d)}"] = (
                    _parquet_digest(p) if p.suffix == ".parquet" else _file_digest(p))

    files("simulate", ["simulate", "--condition", "high", "--noise", "0.09", "--disturbance",
                       "--seed", "7", "--duration", "120"], "sim", (".csv", ".json"))
    for ctl in CONTROLLERS[1:]:
        files(f"simulate-{ctl}", ["simulate", "--condition", "middle", "--controller", ctl,
                                  "--duration", "10", "--noise", "0.01", "--seed", "3"],
              f"sim-{ctl}", (".csv", ".json"))
    files("simulate-pwpf", ["simulate", "--condition", "low", "--thruster", "pwpf",
                            "--duration", "20"], "sim-pwpf", (".csv", ".json"))
    files("campaign", ["campaign", "--runs", "200", "--condition", "high", "--duration", "30",
                       "--noise", "0.01", "--disturbance", "--seed", "11", "--chunk-size", "64"],
          "camp", (".parquet",))
    files("sweep", ["sweep", "--a1", "1:3:2", "--a2", "5:20:2", "--no-plot"], "sweep",
          (".csv",))
    files("reproduce", ["reproduce", "--duration", "20"], "repro", (".json",))
    files("compare", ["compare", "--runs", "20", "--duration", "20", "--quiet"], "cmp",
          (".csv",))
    files("export", ["export", "--format", "c", "--condition", "high"], "exp",
          (".c", ".h", ".csv", ".json"))
    return out


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", help="directory for manifest.json")
    ap.add_argument("--compare", nargs=2, metavar=("BEFORE", "AFTER"))
    ns = ap.parse_args()
    if ns.compare:
        a = json.loads((Path(ns.compare[0]) / "manifest.json").read_text())
        b = json.loads((Path(ns.compare[1]) / "manifest.json").read_text())
        diff = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        for k in diff:
            print(f"DIFFERS {k}: {a.get(k)} -> {b.get(k)}")
        print(f"{len(a)} entries before, {len(b)} after, {len(diff)} differ")
        return 1 if diff else 0
    dest = Path(ns.out)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        manifest = collect(Path(tmp))
    (dest / "manifest.json").write_text(json.dumps(manifest, indent=1, sort_keys=True))
    print(f"{len(manifest)} entries -> {dest / 'manifest.json'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
