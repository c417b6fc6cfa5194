"""The whole study on Ray Tune.

config.py   tune_configs/sweep.yaml + the grid YAMLs -> SweepPlan (validated before Ray starts)
trial.py    one Tune trial: train a manager at one setting, evaluate it, write its rows
bundle_trial.py  one Tune trial that trains a bundle of settings at once (``tune.bundle_size`` > 1)
collect.py  Tune's results -> the finished trials' tables, naming every trial that did not finish
seeds.py    ``rayso sweep --seeds N``: the study at N Tier I training seeds, and their table
ray_cluster.py  join a Ray cluster, or start a local one with the dashboard on loopback
run.py      the sweep: Tier I, the grids, aggregation, figures and report; ``rayso sweep``
publish.py  ``rayso results``: a finished results folder -> docs/results/<profile>/
"""
