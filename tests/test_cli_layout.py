"""The command line's layout: all click code lives in ``gpcpid.cli``, one module per command,
and ``--controller`` is a declared option of ``design`` and ``simulate`` (no callback swap)."""

from __future__ import annotations

import ast
from pathlib import Path

import gpcpid
from gpcpid.cli import main

SRC = Path(gpcpid.__file__).parent


def _imports(path: Path) -> set[str]:
    names: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            names.update(a.name.split(".")[0] for a in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and not node.level:
            names.add(node.module.split(".")[0])
    return names


def test_no_library_module_imports_click():
    bad = [str(p.relative_to(SRC)) for p in SRC.rglob("*.py")
           if p.relative_to(SRC).parts[0] != "cli" and "click" in _imports(p)]
    assert bad == []


def test_one_module_per_command():
    for name, cmd in main.commands.items():
        assert cmd.callback is not None
        assert cmd.callback.__module__ == f"gpcpid.cli.{name}", name


def test_controller_is_a_declared_option():
    for name in ("design", "simulate"):
        cmd = main.commands[name]
        assert [p.name for p in cmd.params][-1] == "controller"
        assert cmd.callback.__module__ == f"gpcpid.cli.{name}"
    assert "controller" not in [p.name for p in main.commands["export"].params]
