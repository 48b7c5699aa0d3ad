"""The shape of the package (docs/architecture.md): layers, no cycles, no private imports.

The layer order itself is import-linter's contract in pyproject.toml (``lint-imports``, run by
.ci/run and here); these tests add what a layers contract does not say:

* zero import cycles between the package's modules (Tarjan's strongly connected components on
  grimp's import graph, the graph import-linter checks);
* no module imports an underscored name of another module, neither ``from m import _x`` nor
  ``alias._x`` on an imported gpcpid module;
* imports sit at the top of the file, except the heavy optional ones (numba, pandas,
  python-control, scipy, Dask, matplotlib, ...), those of the CLI package (deferred so that
  ``gpcpid --help`` starts fast) and any other with a one-line reason (a comment on the line
  or the line above);
* no module past the size bound unless it says why (``docs/architecture.md``).
"""

from __future__ import annotations

import ast
import shutil
import subprocess
import sys
from pathlib import Path

import grimp
import pytest

import gpcpid

# the source tree (CI installs the package non-editable; its files are these)
ROOT = Path(__file__).resolve().parent.parent
PKG = ROOT / "src" / "gpcpid"

# third-party modules heavy enough (import time, memory) to be imported where they are used
HEAVY = {"numba", "pandas", "control", "scipy", "dask", "distributed", "matplotlib", "osqp",
         "uvicorn", "starlette", "pyarrow", "playwright", "plotly", "threadpoolctl", "psutil",
         "pydantic", "rich"}
# modules allowed past ~600 lines: one concept that does not split (reason in
# docs/architecture.md)
LONG_OK: dict[str, str] = {}
MAX_LINES = 650


def _modules() -> list[tuple[str, Path]]:
    out = []
    for p in sorted(PKG.rglob("*.py")):
        rel = p.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out.append((".".join(parts), p))
    return out


def test_import_linter_contract_kept():
    exe = shutil.which("lint-imports")
    if exe is None:
        pytest.skip("import-linter not installed (it is in the test extra)")
    res = subprocess.run([exe], capture_output=True, text=True, cwd=ROOT, check=False)
    assert res.returncode == 0, res.stdout[-4000:] + res.stderr[-2000:]


def _sccs(nodes: list[str], edges: dict[str, set[str]]) -> list[list[str]]:
    """Tarjan's strongly connected components (iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in nodes:
        if root in index:
            continue
        work = [(root, iter(sorted(edges.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(edges.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                out.append(comp)
    return out


def test_sccs_finds_a_cycle():  # the cycle finder itself
    edges = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    comps = [sorted(c) for c in _sccs(["a", "b", "c", "d"], edges) if len(c) > 1]
    assert comps == [["a", "b", "c"]]


def test_no_import_cycles():
    graph = grimp.build_graph("gpcpid", exclude_type_checking_imports=True)
    nodes = sorted(graph.modules)
    # the root package re-exports lazily (PEP 562) and imports nothing at run time
    edges = {m: {t for t in graph.find_modules_directly_imported_by(m) if t != "gpcpid"}
             for m in nodes}
    cycles = [sorted(c) for c in _sccs(nodes, edges) if len(c) > 1]
    assert cycles == [], cycles


def _imported_module_aliases(tree: ast.Module) -> dict[str, str]:
    out = {}
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for a in node.names:
                if a.name.startswith("gpcpid.") and a.asname:
                    out[a.asname] = a.name
    return out


def _private_uses(mod: str, path: Path) -> list[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module and \
                node.module.startswith("gpcpid"):
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__") and node.module != mod:
                    found.append(f"{mod}:{node.lineno} from {node.module} import {a.name}")
        if isinstance(node, ast.ImportFrom) and node.level:
            found.append(f"{mod}:{node.lineno} relative import (the package uses absolute ones)")
    aliases = _imported_module_aliases(tree)
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and \
                node.value.id in aliases and node.attr.startswith("_") and \
                not node.attr.startswith("__"):
            found.append(f"{mod}:{node.lineno} {aliases[node.value.id]}.{node.attr}")
    return found


def test_private_scan_catches_both_forms(tmp_path):
    p = tmp_path / "m.py"
    p.write_text("import gpcpid.sim.kernel as k\nfrom gpcpid.plant.roll import _x\nk._y\n")
    assert len(_private_uses("gpcpid.other", p)) == 2


def test_no_cross_module_private_imports():
    found = [f for mod, p in _modules() for f in _private_uses(mod, p)]
    assert found == [], "\n".join(found)


def _late_imports(mod: str, path: Path) -> list[str]:
    lines = path.read_text(encoding="utf-8").splitlines()
    tree = ast.parse("\n".join(lines))
    found = []
    top = {id(n) for n in tree.body}
    for node in ast.walk(tree):
        if not isinstance(node, (ast.Import, ast.ImportFrom)) or id(node) in top:
            continue
        names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
            [node.module or ""]
        if all(n.split(".")[0] in HEAVY for n in names):
            continue
        if mod.startswith("gpcpid.cli"):
            continue  # the CLI defers the library so that `gpcpid --help` starts fast
        here = lines[node.lineno - 1]
        above = lines[node.lineno - 2].strip() if node.lineno > 1 else ""
        if "#" in here or above.startswith("#"):
            continue
        found.append(f"{mod}:{node.lineno} {here.strip()}")
    return found


def test_imports_at_the_top_unless_heavy_or_explained():
    found = []
    for mod, p in _modules():
        # a module-level `if TYPE_CHECKING:` or try/except block still counts as the top
        tree = ast.parse(p.read_text(encoding="utf-8"))
        top_blocks = [n for n in tree.body if isinstance(n, (ast.If, ast.Try))]
        late = _late_imports(mod, p)
        top_lines = {sub.lineno for b in top_blocks for sub in ast.walk(b)
                     if isinstance(sub, (ast.Import, ast.ImportFrom))}
        found += [f for f in late if int(f.split(":")[1].split()[0]) not in top_lines]
    assert found == [], "\n".join(found)


def test_modules_within_the_size_bound():
    long = [f"{mod} ({sum(1 for _ in p.open(encoding='utf-8'))} lines)" for mod, p in _modules()
            if mod not in LONG_OK and sum(1 for _ in p.open(encoding="utf-8")) > MAX_LINES]
    assert long == [], long


def test_library_reads_no_argv_and_has_no_click_outside_cli():
    found = []
    for mod, p in _modules():
        if mod.startswith("gpcpid.cli"):
            continue
        text = p.read_text(encoding="utf-8")
        tree = ast.parse(text)
        for node in ast.walk(tree):
            if isinstance(node, ast.Attribute) and node.attr == "argv" and \
                    isinstance(node.value, ast.Name) and node.value.id == "sys":
                found.append(f"{mod}:{node.lineno} sys.argv")
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] if isinstance(node, ast.Import) else \
                    [node.module or ""]
                if any(n.split(".")[0] in ("click", "argparse") for n in names):
                    found.append(f"{mod}:{node.lineno} imports {names}")
            if isinstance(node, ast.Attribute) and node.attr == "environ" and \
                    isinstance(node.value, ast.Name) and node.value.id == "os":
                found.append(f"{mod}:{node.lineno} os.environ")
    assert found == [], "\n".join(found)


def test_public_api_one_name_per_concept():
    for name in gpcpid.__all__:
        assert getattr(gpcpid, name) is not None, name
    for name in ("design_autopilot", "tune", "simulate", "run_campaign", "time_optimal",
                 "ReferenceModel", "zn_gains", "simc_gains", "amigo_gains", "migo_gains"):
        assert name in gpcpid.__all__, name
    # no module-class swap: the package is a plain module
    assert type(sys.modules["gpcpid"]) is type(ast)


def _resolves(ref: str) -> bool:
    import importlib

    parts = ref.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        try:
            for a in parts[i:]:
                obj = getattr(obj, a)
        except AttributeError:
            return False
        return True
    return False


def test_every_dotted_name_in_the_docs_exists():
    """Every ``gpcpid.x.y`` the README, docs/ and the docstrings name is importable (a move
    that leaves a stale name behind fails here)."""
    import re

    pat = re.compile(r"\bgpcpid(?:\.[A-Za-z_]\w*)+")
    files = [ROOT / "README.md", *(ROOT / "docs").glob("*.md"), *PKG.rglob("*.py")]
    stale = sorted({(m.group(0), f.name) for f in files if f.exists()
                    for m in pat.finditer(f.read_text(encoding="utf-8"))
                    if not m.group(0).endswith((".py", ".md", ".toml", ".csv", ".json"))
                    and not _resolves(m.group(0))})
    assert stale == [], stale


def test_names_listed_after_a_module_in_the_docs_exist():
    """A module followed by a list of its names, ``gpcpid.x (`a`, `b`)`` in README.md and
    docs/, names attributes of that module (docs/flight-code.md once listed three names that
    ``gpcpid.export`` did not expose)."""
    import importlib
    import re

    pat = re.compile(r"`(gpcpid(?:\.[A-Za-z_]\w*)*)`\s*\(((?:`[A-Za-z_]\w*`,?\s*)+)\)")
    files = [ROOT / "README.md", *(ROOT / "docs").glob("*.md")]
    missing = []
    for f in files:
        text = " ".join(f.read_text(encoding="utf-8").split())
        for m in pat.finditer(text):
            try:
                mod = importlib.import_module(m.group(1))
            except ImportError:
                continue  # not a module: test_every_dotted_name_in_the_docs_exists
            missing += [f"{f.name}: {m.group(1)}.{n}" for n in re.findall(r"`(\w+)`", m.group(2))
                        if not hasattr(mod, n)]
    assert missing == [], missing


# the numba kernels' loop bodies: one sample of the loop each, kept in one piece so LLVM sees
# (and vectorises) the whole step
LONG_FUNCTIONS_OK = {("gpcpid.sim.kernel", "run_one"), ("gpcpid.sim.lanes", "lane_steps")}
MAX_FUNCTION_LINES = 130  # "~120", docstring included


def test_functions_within_the_size_bound():
    long = []
    for mod, p in _modules():
        for node in ast.walk(ast.parse(p.read_text(encoding="utf-8"))):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and \
                    (mod, node.name) not in LONG_FUNCTIONS_OK and \
                    node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                long.append(f"{mod}.{node.name} ({node.end_lineno - node.lineno + 1} lines)")
    assert long == [], long
