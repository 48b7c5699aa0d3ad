"""Flight code: the designed (optionally gain-scheduled) autopilot as dependency-free C99.

* :mod:`gpcpid.export.c`: the C generator (``gpcpid_autopilot.h``, ``gpcpid_autopilot.c``,
  the replay harness ``gpcpid_replay.c`` and ``gpcpid_selftest.c``), compilation and running
  of the harness; its C is in the template files ``export/templates/*.c``, ``*.h``.
* :mod:`gpcpid.export.schedule`: reading and validating ``schedule.csv`` (what
  ``gpcpid sweep`` writes) and the Python reference of the bilinear gain interpolation.
* :mod:`gpcpid.export.replay`: the Python reference replay of a trace (the project's own
  strict-IEEE controller step, :func:`gpcpid.control.pid.pid_step` /
  :func:`gpcpid.control.pid.pair_step`)
  and the comparison of command sequences.

See ``docs/flight-code.md``.
"""

from gpcpid.export.c import (
    STRICT_CFLAGS,
    CExport,
    compile_replay,
    design_export,
    run_replay,
    schedule_export,
    write_export,
)
from gpcpid.export.replay import compare_commands, read_trace, replay_controllers, replay_schedule
from gpcpid.export.schedule import Schedule, read_schedule

__all__ = [
    "STRICT_CFLAGS",
    "CExport",
    "Schedule",
    "compare_commands",
    "compile_replay",
    "design_export",
    "read_schedule",
    "read_trace",
    "replay_controllers",
    "replay_schedule",
    "run_replay",
    "schedule_export",
    "write_export",
]
