"""The campaign's code fingerprint: module objects, every numerical module covered, a change in
any of them changes it, a missing source fails loudly."""

from __future__ import annotations

import importlib
import inspect
import os
import shutil
import subprocess
import sys
import types
from pathlib import Path

import pytest

import gpcpid
import gpcpid.campaign.fingerprint as fp
from gpcpid.campaign.directory import campaign_definition

# what decides a run's numbers (issue 18): the kernels, simulate, the controllers the kernel
# runs, the reference model, discretisation, the plant, the campaign's sampling
REQUIRED = {
    "gpcpid.sim.kernel", "gpcpid.sim.lanes", "gpcpid.sim.simulate", "gpcpid.sim.metrics",
    "gpcpid.sim.signals", "gpcpid.sim.subgrid", "gpcpid.control.pid", "gpcpid.control.pwpf",
    "gpcpid.control.reference_model", "gpcpid.control.statespace", "gpcpid.lti.zoh",
    "gpcpid.plant.roll", "gpcpid.campaign.run", "gpcpid.campaign.seeding",
}


def test_modules_are_module_objects_covering_the_numerical_code():
    names = [m.__name__ for m in fp.NUMERIC_MODULES]
    assert all(isinstance(m, types.ModuleType) for m in fp.NUMERIC_MODULES)
    assert REQUIRED <= set(names)
    assert len(names) == len(set(names))
    # every module of the sim package, whatever it is split into
    sim_dir = Path(inspect.getsourcefile(fp.NUMERIC_MODULES[0])).parent
    on_disk = {f"gpcpid.sim.{p.stem}" for p in sim_dir.glob("*.py") if p.stem != "__init__"}
    assert on_disk <= set(names)


def test_fingerprint_is_stable_and_part_of_the_definition():
    from gpcpid.control.pid import DiscretePid, PidGains
    from gpcpid.plant import condition

    a = fp.code_fingerprint()
    assert a == fp.code_fingerprint() and len(a) == 16
    spec = gpcpid.campaign.CampaignSpec(
        plant=condition("high"), runs=2,
        controllers={"fin": DiscretePid(PidGains(17.8, 0.174, 4.07, 0.01), 0.01)})
    assert campaign_definition(spec)["gpcpid_code"] == a


def test_a_change_in_any_module_changes_the_fingerprint(tmp_path, monkeypatch):
    base = fp.code_fingerprint()
    real = inspect.getsourcefile
    seen = {base}
    for m in fp.NUMERIC_MODULES:
        changed = tmp_path / f"{m.__name__}.py"
        changed.write_bytes(Path(real(m)).read_bytes() + b"\n# one more line\n")
        monkeypatch.setattr(inspect, "getsourcefile",
                            lambda obj, _m=m, _c=changed: str(_c) if obj is _m else real(obj))
        new = fp.code_fingerprint()
        assert new not in seen, m.__name__
        seen.add(new)
        monkeypatch.setattr(inspect, "getsourcefile", real)
    assert fp.code_fingerprint() == base


def test_a_missing_source_raises(tmp_path, monkeypatch):
    ghost = types.ModuleType("gpcpid.sim.ghost")
    ghost.__file__ = str(tmp_path / "ghost.py")  # never written
    with pytest.raises(fp.FingerprintError, match=r"gpcpid\.sim\.ghost"):
        fp.code_fingerprint([ghost])
    monkeypatch.setattr(fp, "NUMERIC_MODULES", (*fp.NUMERIC_MODULES, ghost))
    with pytest.raises(fp.FingerprintError):
        fp.code_fingerprint()
    with pytest.raises(fp.FingerprintError, match="no source file"):
        fp.code_fingerprint([sys])  # built in: no file


def test_package_discovery_covers_a_new_module(tmp_path, monkeypatch):
    pkg = tmp_path / "fp_probe_pkg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "kernel.py").write_text("X = 1\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    import fp_probe_pkg

    assert [m.__name__ for m in fp.package_modules(fp_probe_pkg)] == [
        "fp_probe_pkg", "fp_probe_pkg.kernel"]
    (pkg / "rng.py").write_text("Y = 2\n")  # a split of the kernel
    importlib.invalidate_caches()
    assert [m.__name__ for m in fp.package_modules(fp_probe_pkg)] == [
        "fp_probe_pkg", "fp_probe_pkg.kernel", "fp_probe_pkg.rng"]
    for name in ("fp_probe_pkg.rng", "fp_probe_pkg.kernel", "fp_probe_pkg"):
        sys.modules.pop(name, None)


PROBE = """
import inspect, os, sys
import gpcpid.campaign.fingerprint as fp
import gpcpid.control.reference_model as rm
print(fp.code_fingerprint())
os.remove(inspect.getsourcefile(rm))
try:
    fp.code_fingerprint()
except fp.FingerprintError as e:
    print("raised", e)
"""


def test_edited_and_deleted_files_of_a_copied_package(tmp_path):
    """End to end on a copy of the package: the same sources give the same fingerprint, an
    edit of the reference model changes it, a deleted file raises."""
    src = Path(inspect.getsourcefile(gpcpid)).parent
    copy = tmp_path / "src" / "gpcpid"
    shutil.copytree(src, copy, ignore=shutil.ignore_patterns("__pycache__"))
    env = {**os.environ, "PYTHONPATH": str(tmp_path / "src"), "PYTHONDONTWRITEBYTECODE": "1"}

    def probe() -> list[str]:
        out = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                             env=env, check=True).stdout.splitlines()
        assert out[1].startswith("raised gpcpid.control.reference_model"), out
        return out

    same = probe()
    assert same[0] == fp.code_fingerprint()
    shutil.copytree(src, copy, dirs_exist_ok=True,
                    ignore=shutil.ignore_patterns("__pycache__"))  # restore the deleted file
    f = copy / "control" / "reference_model.py"
    f.write_text(f.read_text() + "\n# a change that could change the trajectory\n")
    assert probe()[0] != same[0]
