"""The whole study on Ray Tune.

config.py   tune_configs/sweep.yaml + the grid YAMLs -> SweepPlan (validated before Ray starts)
trial.py    one Tune trial: train a manager at one setting, evaluate it, write its rows
ray_cluster.py  join a Ray cluster, or start a local one with the dashboard on loopback
run.py      the sweep: Tier I, the grids, aggregation, figures and report; ``rayso sweep``
publish.py  ``rayso results``: a finished results folder -> docs/results/<profile>/
"""
