"""Tier II: train the DQN resource manager over the frozen workers, and evaluate managers.

config.py       tune_configs/tier2.yaml -> Tier2Config
manager_env.py  B worlds with the frozen workers inside, as a Gymnasium env
runner.py       the manager's EnvRunner (a lean loop over the vector env)
managers.py     static, random, learned and rule-tree managers behind one interface
train.py        the RLlib run, the saved Q module, ``rayso train-manager``
bundle.py       K grid settings trained at once as one stacked population, one manager each
teams.py        several managers over a partition of the workers (``tier2.groups``)
team_env.py     those managers as the agents of one RLlib multi-agent env
evaluate.py     every manager on the same held-out games -> tidy CSVs, ``rayso evaluate``
"""
