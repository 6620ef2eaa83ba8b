"""Fault campaigns: every fault subset × start poses × noise × controllers (``dmfftc sweep``)."""

from dmfftc.campaign.runner import FIELDS, read_rows, run_campaign, run_episode
from dmfftc.campaign.spec import Episode, SweepSpec, episodes, load_sweep_spec, start_poses
from dmfftc.campaign.summary import plot_rmse_by_subset, summarize, write_summary

__all__ = [
    "FIELDS",
    "Episode",
    "SweepSpec",
    "episodes",
    "load_sweep_spec",
    "plot_rmse_by_subset",
    "read_rows",
    "run_campaign",
    "run_episode",
    "start_poses",
    "summarize",
    "write_summary",
]
