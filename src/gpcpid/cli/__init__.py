"""The command line: all click code lives in this package (``gpcpid = gpcpid.cli:main``)."""

from gpcpid.cli.root import main

__all__ = ["main"]
