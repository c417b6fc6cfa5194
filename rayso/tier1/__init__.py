"""Tier I: train the workers (DDPG, one module per worker), freeze them, measure what the
resources are worth to them.

    config.py         tune_configs/tier1.yaml -> Tier1Config
    modules.py        module ids, the agent -> module mapping, one worker's RLModuleSpec
    env_runner.py     the batched multi-agent EnvRunner that samples the training games
    train.py          the Tune run, the export, ``rayso train-workers``
    workers.py        FrozenWorkers: the trained actors as one numpy-in numpy-out policy
    scripted.py       the scripted workers (greedy, coordinated), and Tier I folders that name one
    actors.py         inference-only workers on disk: each actor as checksummed plain arrays
    resource_value.py what each static option is worth to a set of workers
"""
