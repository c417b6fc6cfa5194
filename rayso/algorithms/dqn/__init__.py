"""The Tier II DQN on RLlib's new API stack: RLlib's DQN with a flat transition replay, a lean
gradient step and a fused Adam.

    dqn.py                               ManagerDQN: RLlib's DQN, flat replay in its training step
    replay.py                            TransitionReplay: n-step transitions in NumPy ring buffers
    torch/dqn_step.py                    DQNStep: one gradient step on the Learner's own objects
    torch/fused_adam_dqn_torch_learner.py  RLlib's DQN Learner with a fused Adam
    torch/stacked_dqn.py                 StackedQ, StackedDQNStep: K Q-networks updated as one
"""
