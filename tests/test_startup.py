"""Lazy imports: the CLI's entry point and ``import gpcpid`` load none of the heavy libraries
(``gpcpid --help`` stays well under 0.5 s); the package's names still resolve."""

from __future__ import annotations

import subprocess
import sys

HEAVY = ("numba", "scipy", "pandas", "control", "matplotlib", "pyarrow", "pydantic")


def _loaded(code: str) -> list[str]:
    probe = f"{code}\nimport sys\nprint(' '.join(m for m in {HEAVY!r} if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         check=True).stdout
    return out.split()


def test_cli_and_package_import_nothing_heavy():
    assert _loaded("import gpcpid.cli") == []
    assert _loaded("import gpcpid") == []


def test_package_names_resolve_lazily():
    import gpcpid
    from gpcpid import DiscretePid, condition, design_autopilot, simulate

    assert callable(condition) and callable(design_autopilot) and isinstance(DiscretePid, type)
    import gpcpid.sim.simulate  # the module of the concept; the package name is the function

    assert gpcpid.simulate is simulate and gpcpid.sim.simulate.simulate is simulate
    assert set(gpcpid.__all__) <= set(dir(gpcpid))
    try:
        gpcpid.no_such_name  # noqa: B018
    except AttributeError:
        pass
    else:  # pragma: no cover
        raise AssertionError("unknown names must raise AttributeError")
