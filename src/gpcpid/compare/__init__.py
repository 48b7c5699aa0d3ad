"""``gpcpid compare``: every controller of the package on one scenario set."""

from gpcpid.compare.runner import COMPARE_FILES, SCENARIOS, CompareOptions, run_compare

__all__ = ["COMPARE_FILES", "SCENARIOS", "CompareOptions", "run_compare"]
