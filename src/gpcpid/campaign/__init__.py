"""Monte Carlo campaigns. :mod:`gpcpid.campaign.run` defines and runs them in process (chunk
function :func:`run_chunk`); on a directory (resumable, local or on Dask):
:mod:`gpcpid.campaign.directory` (run and summary), :mod:`gpcpid.campaign.store` (manifest and
parts), :mod:`gpcpid.campaign.executor` (where chunks run), :mod:`gpcpid.campaign.fingerprint`
(the code a resume must match)."""

from gpcpid.campaign.run import (
    CampaignResult,
    CampaignSpec,
    run_campaign,
    run_chunk,
    sample_runs,
    summarize,
)

__all__ = ["CampaignResult", "CampaignSpec", "run_campaign", "run_chunk", "sample_runs",
           "summarize"]
