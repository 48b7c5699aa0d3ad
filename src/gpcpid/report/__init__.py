"""``gpcpid reproduce``: every experiment of the paper (E1-E8), with figures, data and an
honest claims report.

>>> from gpcpid.report import ReproduceOptions
>>> ReproduceOptions().duration, ReproduceOptions().reference_deg
(200.0, 20.0)
"""

from gpcpid.report.claims import CLAIM_KEYS, Claim, ExperimentResult, ResultTable
from gpcpid.report.experiments import EXPERIMENTS, FIGURES, figure_names
from gpcpid.report.options import ReproduceOptions
from gpcpid.report.runner import expected_files, parse_only, reproduce

__all__ = [
    "CLAIM_KEYS",
    "EXPERIMENTS",
    "FIGURES",
    "Claim",
    "ExperimentResult",
    "ReproduceOptions",
    "ResultTable",
    "expected_files",
    "figure_names",
    "parse_only",
    "reproduce",
]
