"""Issue 21's contract on the newer commands, from a table (docs/reliability.md).

``sweep --pwpf``, ``compare``, ``export``, ``design|simulate --controller mpc|incremental|
full-gpc``, ``tune`` and ``campaign``: wrong types, out-of-range and non-finite values, huge
integers, foreign and symlinked ``--out``, a directory named like an output file holding a
file, size bounds. Every case runs in-process through ``gpcpid.cli.main`` and asserts: exit
code 2, exactly one stderr line ``gpcpid: error: <field>: <what is allowed>`` naming the
field, no traceback, and the same tree (paths, kinds, sizes, modes) under the working
directory before and after (nothing written, nothing lost). The cases fail validation before
any computation, so the table runs in seconds.

Further down: no command deletes an entry it did not write (an output's name of another kind),
``compare`` may rerun on its own output, ``export --verify`` leaves nothing after a failed
compilation, outputs follow the umask, and the library's keyword checks.
"""

from __future__ import annotations

import os
import re
import stat
from pathlib import Path

import pytest

from gpcpid.cli import main
from gpcpid.errors import InputError
from gpcpid.files.outputs import COMMAND_FILES, OUTPUT_DIRS, check_out

LINE = re.compile(r"^gpcpid: error: (?P<field>[^:\n]+): (?P<what>\S.*)$")
HUGE = "9" * 5000  # past Python's 4300-digit int/str conversion limit


def tree(root: Path) -> list[tuple[str, str, int, int]]:
    """Every entry under ``root`` (hidden ones included, links not followed): path, kind,
    size, mode."""
    out = []
    for dp, dns, fns in os.walk(root):
        for n in dns + fns:
            p = Path(dp) / n
            st = p.lstat()
            kind = ("link" if stat.S_ISLNK(st.st_mode) else "dir" if stat.S_ISDIR(st.st_mode)
                    else "file")
            out.append((str(p.relative_to(root)), kind,
                        st.st_size if kind == "file" else -1, stat.S_IMODE(st.st_mode)))
    return sorted(out)


def run(capsys, args):
    capsys.readouterr()
    try:
        main(args)
        code = 0
    except SystemExit as e:
        code = e.code
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def refused(capsys, root: Path, args: list[str], field: str) -> str:
    """Run ``args`` in ``root``; assert the contract; return the error line."""
    before = tree(root)
    code, _out, err = run(capsys, args)
    lines = err.strip("\n").split("\n")
    assert code == 2, (args[:6], code, err[-2000:])
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert len(lines[0]) < 1000
    m = LINE.match(lines[0])
    assert m, lines[0]
    assert m.group("field") == field or m.group("field").startswith(field), lines[0]
    assert tree(root) == before
    return lines[0]


# ---- flags --------------------------------------------------------------------------------

NONFIN = ["nan", "inf", "-inf", "1e400", "abc", ""]
POS = [*NONFIN, "0", "-1", "-1e-300"]
INT_POS = ["0", "-1", "1.5", "abc", HUGE]

BASE = {
    "pwpf": ["sweep", "--pwpf", "--km", "3", "--tm", "0.5", "--u-on", "0.4", "--u-off", "0.1",
             "--duration", "1", "--no-plot", "--out", "OUT"],
    "compare": ["compare", "--runs", "2", "--duration", "2", "--quiet", "--out", "OUT"],
    "export": ["export", "--condition", "high", "--out", "OUT"],
    "tune": ["tune", "--tf", "1/(s+1)^2", "--method", "gpc"],
    "campaign": ["campaign", "--runs", "4", "--duration", "1", "--chunk-size", "2", "--quiet",
                 "--out", "OUT"],
}
for _k in ("mpc", "incremental", "full-gpc"):
    BASE[f"design-{_k}"] = ["design", "--controller", _k]
    BASE[f"simulate-{_k}"] = ["simulate", "--controller", _k, "--duration", "1", "--out",
                              "OUT"]
CONTROLLERS = ("mpc", "incremental", "full-gpc")

# (base, flag, bad values, field the error must name (default: the flag))
TABLE: list[tuple[str, str, list[str], str | None]] = [
    ("pwpf", "--workers", ["0", "-1", "1000", "abc", "1.5"], None),
    ("pwpf", "--r-fin", POS, None),
    ("pwpf", "--r-thruster", ["-1", "nan"], None),
    ("pwpf", "--ka3", ["0", "nan"], None),
    ("pwpf", "--ts", ["0", "-1", "nan", "inf", "1e-6"], None),
    ("pwpf", "--p", INT_POS, None),
    ("pwpf", "--m", ["0", "-1", "51"], None),
    ("pwpf", "--duration", ["0", "-1", "nan", "1e9"], None),
    ("pwpf", "--min-on", ["1e17", "-1", "nan", "2"], None),
    ("pwpf", "--substeps", ["0", "1001", "1.5"], None),
    ("pwpf", "--km", ["abc", "1:2", "0:1:3:log", "nan", "1:2:0"], None),
    ("pwpf", "--condition", ["x", "", "HIGH"], None),
    ("pwpf", "--actuators", ["x", ""], None),
    ("pwpf", "--noise", ["-1", "nan"], None),
    ("pwpf", "--thruster", ["continuous", "x"], None),
    ("pwpf", "--a1", ["1:2:2"], "--pwpf"),
    ("pwpf", "--step", ["0", "nan"], None),
    ("compare", "--runs", ["0", "-1", "abc", "1.5", "100000000", HUGE], None),
    ("compare", "--duration", ["0", "nan", "inf", "1e9", "abc"], None),
    ("compare", "--condition", ["x", ""], None),
    ("compare", "--thruster", ["x", ""], None),
    ("compare", "--controllers", ["", "x", "zn,zn", "zn,,bogus"], None),
    ("export", "--format", ["py", ""], None),
    ("export", "--ts", ["0", "-1", "nan", "1e-6"], None),
    ("export", "--p", ["0", HUGE], None),
    ("export", "--m", ["0", "51"], None),
    ("export", "--r-fin", ["-1", "nan"], None),
    ("export", "--verify", ["missing.csv"], None),
    ("export", "--schedule", ["missing.csv"], None),
    ("tune", "--ts", ["0", "nan"], None),
    ("tune", "--p", ["0", HUGE], None),
    ("tune", "--m", ["51"], None),
    ("campaign", "--p", ["0", HUGE], None),
    ("campaign", "--m", ["51"], None),
    ("campaign", "--seed", [HUGE], None),
    ("campaign", "--runs", [HUGE], None),
]
for _k in CONTROLLERS:
    TABLE += [
        (f"design-{_k}", "--p", ["0", "-1", HUGE], None),
        (f"design-{_k}", "--m", ["-1", "51"], None),
        (f"design-{_k}", "--ts", ["0", "-1", "nan", "1e-6"], None),
        (f"design-{_k}", "--r-fin", ["-1", "0", "nan"], None),
        (f"design-{_k}", "--r-thruster", ["-1"], None),
        (f"design-{_k}", "--ms", ["nan", "1", "0.5", "inf"], None),
        (f"design-{_k}", "--kappa", ["0"], None),
        (f"design-{_k}", "--q-integral", ["-1"], None),
        (f"design-{_k}", "--reduction", ["x"], None),
        (f"design-{_k}", "--weights", ["x"], None),
        (f"design-{_k}", "--condition", ["x"], None),
        (f"design-{_k}", "--actuators", ["x"], None),
        (f"simulate-{_k}", "--p", ["0", "-1", HUGE], None),
        (f"simulate-{_k}", "--m", ["-1", "51"], None),
        (f"simulate-{_k}", "--duration", ["0", "nan", "1e9"], None),
        (f"simulate-{_k}", "--noise", ["-1", "nan"], None),
        (f"simulate-{_k}", "--seed", ["-1", HUGE], None),
        (f"simulate-{_k}", "--reference", ["step:nan", "foo"], None),
        (f"simulate-{_k}", "--condition", ["x"], None),
    ]


def _with(base: list[str], flag: str, value: str) -> list[str]:
    args = list(base)
    if flag in args:
        args[args.index(flag) + 1] = value
    else:
        args += [flag, value]
    return args


CASES = [pytest.param(_with(BASE[b], flag, v), field or flag, id=f"{b}{flag}={v[:12]!r}")
         for b, flag, values, field in TABLE for v in values]
CASES += [
    pytest.param(["design", "--p", "2000", "--m", "2000"], "--m", id="design-p2000-m2000"),
    pytest.param(["design", "--controller", "full-gpc", "--ts", "1e-4"], "--ts",
                 id="design-full-gpc-tiny-ts"),
    pytest.param(["design", "--controller", "mpc", "--ts", "2e-4"], "--ts",
                 id="design-mpc-tiny-ts"),
    pytest.param(["design", "--controller", "bogus"], "--controller", id="design-bogus"),
    pytest.param([*BASE["simulate-mpc"], "--thruster", "pwpf"], "--thruster",
                 id="simulate-mpc-pwpf"),
    pytest.param([*BASE["simulate-incremental"], "--thruster", "pwpf", "--min-on", "1e17"],
                 "--min-on", id="simulate-incremental-min-on-huge"),
    pytest.param(["simulate", "--thruster", "pwpf", "--min-on", "1e17", "--duration", "1",
                  "--out", "OUT"], "--min-on", id="simulate-min-on-huge"),
    pytest.param(["simulate", "--thruster", "pwpf", "--min-on", "5", "--duration", "1",
                  "--out", "OUT"], "--min-on", id="simulate-min-on-past-run"),
    pytest.param([*BASE["campaign"], "--thruster", "pwpf", "--min-on", "1e17"], "--min-on",
                 id="campaign-min-on-huge"),
    pytest.param([*BASE["export"], "--verify", "trace.csv", "--cc", "no-such-cc-gpcpid"],
                 "--cc", id="export-missing-cc"),
]


@pytest.mark.parametrize(("args", "field"), CASES)
def test_flag_refused(capsys, tmp_path, monkeypatch, args, field):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "trace.csv").write_text("t,reference,roll_measured\n0,0,0\n")
    args = [str(tmp_path / "out") if a == "OUT" else a for a in args]
    refused(capsys, tmp_path, args, field)


# ---- scenario files -----------------------------------------------------------------------

SCENARIOS = [("design-p", f"[design]\np = {HUGE}\n", "design.p"),
             ("seed", f"[simulation]\nseed = {HUGE}\n", "simulation.seed"),
             ("duration", f"[simulation]\nduration = {HUGE}\n", "simulation.duration"),
             ("top-level", f"name = 1\nx = -{HUGE}\n", "x"),
             ("in-array", f"[metrics]\nvariance_window = [{HUGE}]\n", "scenario")]


@pytest.mark.parametrize("controller", [None, "mpc"])
@pytest.mark.parametrize(("text", "field"), [pytest.param(t, f, id=i) for i, t, f in SCENARIOS])
def test_scenario_huge_integer(capsys, tmp_path, monkeypatch, text, field, controller):
    monkeypatch.chdir(tmp_path)
    sc = tmp_path / "s.toml"
    sc.write_text(text)
    args = ["simulate", str(sc), "--out", str(tmp_path / "out")]
    if controller:
        args += ["--controller", controller]
    refused(capsys, tmp_path, args, field)


# ---- output targets -----------------------------------------------------------------------

OUT_BASES = {"pwpf": ("sweep", "pwpf_sweep.csv"), "compare": ("compare", "compare.csv"),
             "export": ("export", "gpcpid_autopilot.c"),
             "simulate-mpc": ("simulate", "trace.csv"),
             "simulate-incremental": ("simulate", "metrics.json"),
             "campaign": ("campaign", "summary.json")}
TARGETS = ["dot", "empty", "symlink", "foreign", "named-like-output", "other-command",
           "file", "no-parent"]


def _target(tmp: Path, what: str, own_name: str, command: str) -> str:
    if what == "dot":
        return "."
    if what == "empty":
        return ""
    (tmp / "foreign").mkdir()
    (tmp / "foreign" / "notes.txt").write_text("mine")
    if what == "symlink":
        (tmp / "link").symlink_to(tmp / "foreign")
        return str(tmp / "link")
    if what == "foreign":
        return str(tmp / "foreign")
    if what == "named-like-output":  # a directory named like an output file, holding a file
        (tmp / "o" / own_name).mkdir(parents=True)
        (tmp / "o" / own_name / "user.txt").write_text("mine")
        return str(tmp / "o")
    if what == "other-command":
        (tmp / "o").mkdir()
        other = "trace.csv" if command != "simulate" else "sweep.csv"
        (tmp / "o" / other).write_text("t\n")
        return str(tmp / "o")
    if what == "file":
        (tmp / "afile").write_text("x")
        return str(tmp / "afile")
    return str(tmp / "missing" / "out")


@pytest.mark.parametrize("base", list(OUT_BASES))
@pytest.mark.parametrize("what", TARGETS)
def test_out_rule(capsys, tmp_path, monkeypatch, base, what):
    monkeypatch.chdir(tmp_path)
    command, own = OUT_BASES[base]
    out = _target(tmp_path, what, own, command)
    line = refused(capsys, tmp_path, _with(BASE[base], "--out", out), "--out")
    assert "--out" in line


# ---- no command deletes what it did not write ---------------------------------------------

def _impostor(p: Path, name: str) -> Path:
    """An entry with an output's name but not of its kind, holding the user's file."""
    if name in OUTPUT_DIRS:  # an output directory that holds a user's subdirectory
        (p / name / "sub").mkdir(parents=True)
        keep = p / name / "sub" / "user.txt"
    else:  # an output file's name on a directory
        (p / name).mkdir(parents=True)
        keep = p / name / "user.txt"
    keep.write_text("the user's")
    return keep


@pytest.mark.parametrize(("command", "name"), [pytest.param(c, n, id=f"{c}-{n}")
                                               for c in sorted(COMMAND_FILES)
                                               for n in sorted(COMMAND_FILES[c])])
def test_no_command_deletes_an_impostor(tmp_path, command, name):
    """Every output name of every command: an entry of that name but another kind is
    foreign (the directory is refused), so no command can replace (delete) it."""
    out = tmp_path / "out"
    keep = _impostor(out, name)
    with pytest.raises(InputError) as ei:
        check_out(out, command)
    assert ei.value.field == "--out" and name in str(ei.value)
    assert keep.read_text() == "the user's"


IMPOSTOR_RUNS = {
    "simulate": ["simulate", "--duration", "1", "--out", "OUT"],
    "sweep": ["sweep", "--a1", "1:2:1", "--a2", "0.5:1:1", "--duration", "1", "--no-plot",
              "--out", "OUT"],
    "reproduce": ["reproduce", "--only", "E1", "--duration", "2", "--no-sensitivity",
                  "--quiet", "--out", "OUT"],
}


@pytest.mark.parametrize("base", [*OUT_BASES, *IMPOSTOR_RUNS])
def test_commands_keep_the_users_entries(capsys, tmp_path, monkeypatch, base):
    """Through the command line: each writing command refuses an ``--out`` whose entries of
    an output's name are the user's (nothing deleted, nothing written)."""
    monkeypatch.chdir(tmp_path)
    args = BASE.get(base) or IMPOSTOR_RUNS[base]
    command = OUT_BASES[base][0] if base in OUT_BASES else base
    out = tmp_path / "out"
    keeps = [_impostor(out, n) for n in sorted(COMMAND_FILES[command])]
    refused(capsys, tmp_path, _with(args, "--out", str(out)), "--out")
    assert all(k.read_text() == "the user's" for k in keeps)


def test_compare_may_rerun_on_its_own_output(tmp_path):
    """compare's outputs are its own (replaceable), like the other commands'; a foreign
    entry beside them is still refused."""
    out = tmp_path / "cmp"
    out.mkdir()
    for n in ("compare.csv", "compare.md", "compare.html", "compare_step.png",
              "compare_noise.svg"):
        (out / n).write_text("x")
    assert check_out(out, "compare") == out
    (out / "notes.txt").write_text("mine")
    with pytest.raises(InputError, match=r"notes\.txt"):
        check_out(out, "compare")


# ---- export --verify: an error leaves nothing ---------------------------------------------

def test_export_verify_failed_compile_leaves_nothing(capsys, tmp_path, monkeypatch):
    """The files are written into the staged directory and verified there: a compiler that
    fails (after the design and the generation) leaves neither ``--out`` nor a temporary."""
    monkeypatch.chdir(tmp_path)
    cc = tmp_path / "bad-cc"
    cc.write_text("#!/bin/sh\necho 'bad-cc: cannot compile' >&2\nexit 1\n")
    cc.chmod(0o755)
    (tmp_path / "trace.csv").write_text("t,reference,roll_measured,roll,u_fin,u_thruster\n"
                                        "0,20,0,0,0,0\n0.01,20,0,0,1,0\n0.02,20,0.")
    line = refused(capsys, tmp_path, [*BASE["export"][:-1], str(tmp_path / "out"),
                                      "--verify", "trace.csv", "--cc", str(cc)], "--cc")
    assert "compilation failed" in line
    assert not (tmp_path / "out").exists()


# ---- file modes ---------------------------------------------------------------------------

@pytest.mark.parametrize("mask", [0o022, 0o002, 0o077])
def test_outputs_follow_the_umask(tmp_path, mask):
    """Staged outputs and atomic JSON files get the umask's modes, not private ones."""
    from gpcpid.files.jsonio import write_json
    from gpcpid.files.outputs import staged_dir

    old = os.umask(mask)
    try:
        with staged_dir(tmp_path / "out", "simulate") as tmp:
            write_json(tmp / "metrics.json", {"a": 1})
            (tmp / "design.json").write_text("{}")
            (tmp / "figures").mkdir()
        write_json(tmp_path / "solo.json", {"b": 2})
    finally:
        os.umask(old)
    for f in (tmp_path / "out" / "metrics.json", tmp_path / "out" / "design.json",
              tmp_path / "solo.json"):
        assert stat.S_IMODE(f.stat().st_mode) == 0o666 & ~mask, f
    for d in (tmp_path / "out", tmp_path / "out" / "figures"):
        assert stat.S_IMODE(d.stat().st_mode) == 0o777 & ~mask, d


def test_current_umask_is_read_without_change():
    from gpcpid.files.modes import current_umask

    old = os.umask(0o027)
    try:
        assert current_umask() == 0o027
        assert current_umask() == 0o027
    finally:
        os.umask(old)


# ---- the library --------------------------------------------------------------------------

def _lib_cases():
    from gpcpid.gpc.autopilot import design_autopilot
    from gpcpid.gpc.channel import design_siso
    from gpcpid.plant import condition

    pl = condition("high")
    return [
        ("autopilot-p-float", lambda: design_autopilot(pl, p=30.0), "p", "integer"),
        ("autopilot-m-float", lambda: design_autopilot(pl, p=30, m=6.0), "m", "integer"),
        ("autopilot-p-huge", lambda: design_autopilot(pl, p=10**5000), "p", "integer"),
        ("autopilot-m-bound", lambda: design_autopilot(pl, p=2000, m=2000), "m", "[1, 50]"),
        ("autopilot-bogus", lambda: design_autopilot(pl, bogus=1), "bogus", "tau_f"),
        ("siso-p-float", lambda: design_siso([1.0], [1.0, 1.0], 0.1, p=30.0), "p", "integer"),
        ("siso-bogus", lambda: design_siso([1.0], [1.0, 1.0], 0.1, bogus=1), "bogus",
         "derivative_on"),
        ("condition-list", lambda: condition(["high"]), "condition", "high"),
        ("condition-dict", lambda: condition({"high": 1}), "condition", "high"),
        ("condition-none", lambda: condition(None), "condition", "high"),
    ]


@pytest.mark.parametrize("i", range(10))
def test_library_keywords(i):
    name, fn, field, allowed = _lib_cases()[i]
    with pytest.raises(InputError) as ei:
        fn()
    assert ei.value.field == field, name
    assert allowed in str(ei.value), (name, str(ei.value))
    assert "\n" not in str(ei.value)


def test_full_order_bound_in_the_library():
    from gpcpid.controllers.full_gpc import design_full_gpc
    from gpcpid.defaults import MAX_FULL_ORDER_STATES
    from gpcpid.plant import condition

    with pytest.raises(InputError, match=f"at most {MAX_FULL_ORDER_STATES}") as ei:
        design_full_gpc(condition("high"), Ts=1e-4)
    assert ei.value.field == "Ts"
