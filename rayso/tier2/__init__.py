"""Tier II: train the DQN resource manager over the frozen workers, and evaluate managers.

config.py       tune_configs/tier2.yaml -> Tier2Config
manager_env.py  B worlds with the frozen workers inside, as a Gymnasium env
runner.py       the run's EnvRunner: K members' worlds, epsilon-greedy over their stacked modules
managers.py     static, random, learned and rule-tree managers behind one interface
train.py        the RLlib run of K >= 1 members (grid settings), their saved managers, ``rayso train-manager``
teams.py        several managers over a partition of the workers (``tier2.groups``)
evaluate.py     every manager on the same held-out games -> tidy CSVs, ``rayso evaluate``
"""
