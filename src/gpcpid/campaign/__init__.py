"""Monte Carlo campaigns. :mod:`gpcpid.campaign.run` runs them in process (chunk function
:func:`run_chunk`); :mod:`gpcpid.campaign.distributed` stores and distributes chunks."""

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
