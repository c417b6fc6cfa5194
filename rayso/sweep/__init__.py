"""The whole study on Ray Tune.

config.py   tune_configs/sweep.yaml + the grid YAMLs -> SweepPlan (validated before Ray starts)
trial.py    one Tune trial of one setting or a bundle: train its managers as one run, evaluate, write rows
collect.py  Tune's results -> the finished trials' tables, naming every trial that did not finish
draws.py    ``rayso sweep --draws K``: the study at K training draws, and the study of all of them
ray_cluster.py  join a Ray cluster, or start a local one with the dashboard on loopback
run.py      the sweep: Tier I, the grids, aggregation, figures and report; ``rayso sweep``
publish.py  ``rayso results``: a finished results folder -> docs/results/<profile>/
"""
