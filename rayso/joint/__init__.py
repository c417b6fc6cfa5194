"""Joint learning: the workers and the manager trained together in one run (design.md §3.4).

budget.py      the joint run's configs at the two-tier study's budget (games and updates)
env_runner.py  Tier I's batched runner with the learning manager granting each step's option
algorithm.py   RLlib DDPG for the workers with the manager's DQN learner beside it, one run
train.py       the joint run's RLlib config, and its manager saved as a Tier II checkpoint
"""
