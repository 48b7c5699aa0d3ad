"""The package version, in one place (read by ``gpcpid.__version__`` and the outputs' records)."""

VERSION = "0.1.0"
