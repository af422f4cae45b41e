"""``icct sweep``: many training, distillation or PNT runs (seeds x tree sizes) as Ray Tune
trials, on one machine or a cluster, with a results table, a Pareto plot and a summary.

``spec`` reads SWEEP.toml (no torch, no Ray); ``trial`` runs one trial in a Ray worker;
``results`` writes results.csv, summary.md and pareto.png; ``runner`` drives Ray Tune.
"""

from .spec import SweepError, Trial, check_trials, parse_doc, parse_sweep

__all__ = ["SweepError", "Trial", "check_trials", "parse_doc", "parse_sweep"]
