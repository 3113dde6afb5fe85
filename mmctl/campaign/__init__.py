"""Campaigns: parameter sweeps and Monte-Carlo fault campaigns on Dask distributed.

``from mmctl.campaign import Campaign``; ``df = Campaign.load("sweep.toml").run()``
(see :mod:`.runner`). The pieces: :mod:`.spec` (campaign files, axes, validation),
:mod:`.keys` (dotted scenario keys), :mod:`.executor` (:func:`run_tasks`, the Dask
executor every multi-run command shares), :mod:`.security` (TLS to a remote
scheduler: ``--security FILE``), :mod:`.table`, :mod:`.plots`, :mod:`.report`. Guide: ``docs/campaigns.md``.

Layer: above ``mmctl.sim`` and ``mmctl.analysis``; nothing below imports it.
"""
from __future__ import annotations

from .._lazy import lazy_exports

#: public name -> the submodule that defines it (imported on first use: the command
#: line's ``--help`` does not load Dask or pandas)
_WHERE = {"Task": "executor", "run_task": "executor", "run_tasks": "executor",
          "warm_up": "executor", "CampaignError": "keys", "Campaign": "runner",
          "CampaignSpec": "spec", "load_campaign": "spec"}

__all__ = ["Campaign", "CampaignError", "CampaignSpec", "Task", "load_campaign", "run_task",
           "run_tasks", "warm_up"]


__getattr__, __dir__ = lazy_exports(__name__, _WHERE)
