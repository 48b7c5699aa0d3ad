"""C99 generator of the roll autopilot, and compilation / running of its replay harness: the
namespace of the C export (the C itself lives in ``export/templates/``).

Three files go to the output folder (every ``.c`` in it compiles together,
``cc -std=c99 ... DIR/*.c -lm -o replay``):

``gpcpid_autopilot.h``
    The interface: ``gpcpid_real`` (``double``; ``float`` with ``-DGPCPID_SINGLE``), the
    parameter, state and command structs, ``gpcpid_init`` and ``gpcpid_step``; a comment block
    with every parameter, the package version and the design hash.
``gpcpid_autopilot.c``
    The controller: the equations of :mod:`gpcpid.control.pid` (``pid_core``, ``pid_integrate``,
    ``pid_update``, ``pair_update``) operation for operation and in the same order, so that
    compiled without floating-point contraction (``-ffp-contract=off``) it computes bit for bit
    what :func:`gpcpid.control.pid.pid_step` / :func:`gpcpid.control.pid.pair_step` compute; for a
    schedule,
    the gain tables and their bilinear interpolation (:mod:`gpcpid.export.schedule`). No
    dynamic memory, no recursion, fixed-size arrays, ``<math.h>`` only.
``gpcpid_replay.c``
    A harness with its own ``main``: ``replay IN.csv OUT.csv [Y0]`` reads a ``trace.csv``
    (columns found by name: ``t``, ``reference``, ``roll_measured``, for a schedule also the
    two scheduling variables) and writes ``t,u_fin,u_thruster``, one row per input row.
``gpcpid_selftest.c``
    ``gpcpid_selftest()``: the autopilot on built-in inputs against the commands the generator
    computed with the project's reference.

Where it is made: :mod:`gpcpid.export.design_c` (one design), :mod:`gpcpid.export.schedule_c`
(a gain schedule), :mod:`gpcpid.export.artifact` (:class:`CExport` and the parts both write
alike), :mod:`gpcpid.export.templates` (the C files and their ``${name}`` placeholders),
:mod:`gpcpid.export.literals` (exact numbers, tables, comments) and
:mod:`gpcpid.export.harness` (writing, compiling, running and verifying).
"""

from gpcpid.export.artifact import FILES, CExport, design_hash
from gpcpid.export.design_c import (
    controllers_for,
    design_export,
    feedforward_for,
    reference_model_for,
)
from gpcpid.export.harness import (
    STRICT_CFLAGS,
    TOLERANCE,
    compile_replay,
    run_replay,
    verify_export,
    write_export,
)
from gpcpid.export.schedule_c import schedule_export

__all__ = [
    "FILES",
    "STRICT_CFLAGS",
    "TOLERANCE",
    "CExport",
    "compile_replay",
    "controllers_for",
    "design_export",
    "design_hash",
    "feedforward_for",
    "reference_model_for",
    "run_replay",
    "schedule_export",
    "verify_export",
    "write_export",
]
