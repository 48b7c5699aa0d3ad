"""The campaign's code fingerprint: a hash of the source of every module that decides a run's
numbers.

A resumed campaign directory must have been computed by the same numerical code, not only the
same version number (an editable install changes code without changing the version), so the
fingerprint is part of the manifest's definition (:func:`gpcpid.campaign.directory.
campaign_definition`). The modules are *module objects*, imported here, not path strings: a
module that moves or disappears fails at import, and a module whose source file cannot be
read raises :class:`FingerprintError`; neither can silently drop out of the hash.

:data:`NUMERIC_MODULES` is every module of the :mod:`gpcpid.sim` package (discovered with
:mod:`pkgutil`, so a module split off the kernel is covered without a list to edit) followed by
:data:`NUMERIC_EXTRA`, the modules outside ``sim`` that the kernel or the campaign's run
sampling execute. To cover a new module outside ``sim``, add it to :data:`NUMERIC_EXTRA`.
"""

from __future__ import annotations

import hashlib
import importlib
import inspect
import pkgutil
from collections.abc import Iterable
from pathlib import Path
from types import ModuleType

import gpcpid.campaign.arrow
import gpcpid.campaign.run
import gpcpid.campaign.seeding
import gpcpid.control.feedforward
import gpcpid.control.measurement_filter
import gpcpid.control.pid
import gpcpid.control.pwpf
import gpcpid.control.reference_model
import gpcpid.control.statespace
import gpcpid.lti.zoh
import gpcpid.plant.roll
import gpcpid.sim

__all__ = ["NUMERIC_EXTRA", "NUMERIC_MODULES", "FingerprintError", "code_fingerprint",
           "numeric_modules", "package_modules", "source_bytes"]


class FingerprintError(RuntimeError):
    """The source of a fingerprinted module cannot be found or read."""


def package_modules(package: ModuleType) -> tuple[ModuleType, ...]:
    """``package`` and all its modules (recursively), imported, sorted by name."""
    names = sorted(m.name for m in pkgutil.walk_packages(package.__path__,
                                                          package.__name__ + "."))
    return (package, *(importlib.import_module(n) for n in names))


NUMERIC_EXTRA: tuple[ModuleType, ...] = (
    gpcpid.control.feedforward,       # the model-following feedforward (what r_seen, u_ff are)
    gpcpid.control.measurement_filter,  # the measurement filter inlined in the kernel
    gpcpid.control.pid,               # the discrete PID update inlined in the kernel
    gpcpid.control.pwpf,              # the PWPF modulator (on/off valve)
    gpcpid.control.reference_model,   # what the controllers see as the reference
    gpcpid.control.statespace,        # the state-space controller block layout
    gpcpid.lti.zoh,                   # discretisation of the plant and its delays
    gpcpid.plant.roll,                # the plant, its actuators and sensor
    gpcpid.campaign.run,              # the campaign spec, run dispersion, chunk functions
    gpcpid.campaign.seeding,          # the per-run random streams
    gpcpid.campaign.arrow,            # the stored column types
)
"""The modules outside :mod:`gpcpid.sim` that change a run's numbers."""


def numeric_modules(extra: Iterable[ModuleType] = NUMERIC_EXTRA) -> tuple[ModuleType, ...]:
    """Every module of :mod:`gpcpid.sim` (discovered now) followed by ``extra``."""
    return (*package_modules(gpcpid.sim), *extra)


NUMERIC_MODULES: tuple[ModuleType, ...] = numeric_modules()
"""The modules whose code decides a run's numbers (hashed by :func:`code_fingerprint`)."""


def source_bytes(module: ModuleType) -> bytes:
    """The bytes of ``module``'s source file; :class:`FingerprintError` when it has none or it
    cannot be read."""
    try:
        path = inspect.getsourcefile(module)
    except TypeError:  # a built-in or a module without a file
        path = None
    if path is None:
        raise FingerprintError(f"{module.__name__}: no source file to fingerprint")
    try:
        return Path(path).read_bytes()
    except OSError as e:
        raise FingerprintError(f"{module.__name__}: cannot read its source {path} "
                               f"({e.strerror or e})") from None


def code_fingerprint(modules: Iterable[ModuleType] | None = None) -> str:
    """SHA-256 (16 hex digits) of the names and sources of ``modules`` (default
    :data:`NUMERIC_MODULES`), in order. Raises :class:`FingerprintError` if a source is
    missing."""
    h = hashlib.sha256()
    for m in NUMERIC_MODULES if modules is None else modules:
        h.update(m.__name__.encode() + b"\0" + source_bytes(m) + b"\0")
    return h.hexdigest()[:16]
