"""Campaigns: parameter sweeps and Monte-Carlo studies of the closed loop on Dask (``iqv-sweep``).

:func:`run_campaign` runs a :class:`Campaign` (a base scenario, factors, a design) on a Dask cluster and
returns the results table; see :mod:`orchestrator.campaign.api` for an example and the submodules for
the parts: factors, design, cases, expand, engine, worker, shipping (the files that travel to the workers),
inprocess_engine, store, plot, cli.
"""

from .api import CampaignInterrupted, run_campaign
from .factors import CampaignError, Factor, make_factor
from .spec import Campaign, load_campaign
from .store import read_table

__all__ = ["Campaign", "CampaignError", "CampaignInterrupted", "Factor", "load_campaign", "make_factor",
           "read_table", "run_campaign"]
