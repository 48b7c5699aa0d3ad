"""The command line's layout: one module per command, and ``--controller`` a declared option of
``design`` and ``simulate`` (no callback swap). (No click outside ``gpcpid.cli``:
tests/test_architecture.py.)"""

from __future__ import annotations

from gpcpid.cli import main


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
