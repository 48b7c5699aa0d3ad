"""The command line: all click code lives in this package (``gpcpid = gpcpid.cli:main``).

:mod:`gpcpid.cli.root` holds the group and its error handling, one module per command holds
that command, :mod:`gpcpid.cli.options` and :mod:`gpcpid.cli.thruster_flags` the options that
several commands share, :mod:`gpcpid.cli.validate` the up-front checks of the input.
"""

from gpcpid.cli.analyze import analyze_cmd
from gpcpid.cli.campaign import campaign_cmd
from gpcpid.cli.compare import compare_cmd
from gpcpid.cli.design import design_cmd
from gpcpid.cli.export import export_cmd
from gpcpid.cli.fly import fly_cmd
from gpcpid.cli.reproduce import reproduce_cmd
from gpcpid.cli.root import main
from gpcpid.cli.serve import serve_cmd
from gpcpid.cli.simulate import simulate_cmd
from gpcpid.cli.sweep import sweep_cmd
from gpcpid.cli.trajectory import trajectory_cmd
from gpcpid.cli.tune import tune_cmd

for _cmd in (design_cmd, tune_cmd, simulate_cmd, campaign_cmd, reproduce_cmd, sweep_cmd,
             serve_cmd, export_cmd, compare_cmd, analyze_cmd):
    main.add_command(_cmd)
del _cmd
main.add_command(trajectory_cmd)
main.add_command(fly_cmd)

__all__ = ["main"]
