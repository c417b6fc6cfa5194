"""A general hyperparameter search on Ray Tune: ``rayso search --config tune_configs/search/<name>.yaml``.

config.py    the search YAML -> a validated ``SearchConfig`` (space over dotted keys of a stage)
trainable.py one trial: train the stage at the sampled config, report a held-out metric every K games
run.py       Tuner (ASHA, Optuna or random/grid), resume, then the report
report.py    results/search/<name>/trials.csv, the figure, the best config as a profile block
"""
