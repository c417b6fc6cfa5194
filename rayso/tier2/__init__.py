"""Tier II: train the DQN resource manager over the frozen workers, and evaluate managers.

config.py       tune_configs/tier2.yaml -> Tier2Config
manager_env.py  B worlds with the frozen workers inside, as a Gymnasium env
runner.py       the manager's EnvRunner (a lean loop over the vector env)
managers.py     static, random, learned and rule-tree managers behind one interface
train.py        the RLlib run, the saved Q module, ``rayso train-manager``
evaluate.py     every manager on the same held-out games -> tidy CSVs, ``rayso evaluate``
"""
