"""Campaigns: parameter sweeps and Monte-Carlo fault campaigns on Dask distributed.

``from mmctl.campaign import Campaign``; ``df = Campaign.load("sweep.toml").run()``
(see :mod:`.runner`). The pieces: :mod:`.spec` (campaign files, axes, validation),
:mod:`.keys` (dotted scenario keys), :mod:`.executor` (:func:`run_tasks`, the Dask
executor every multi-run command shares), :mod:`.security` (TLS to a remote
scheduler: ``--security FILE``), :mod:`.table`, :mod:`.plots`, :mod:`.report`. Guide: ``docs/campaigns.md``.

Layer: above ``mmctl.sim`` and ``mmctl.analysis``; nothing below imports it.
"""
from .executor import Task, run_task, run_tasks, warm_up
from .keys import CampaignError
from .runner import Campaign
from .spec import CampaignSpec, load_campaign

__all__ = ["Campaign", "CampaignError", "CampaignSpec", "Task", "load_campaign", "run_task",
           "run_tasks", "warm_up"]
