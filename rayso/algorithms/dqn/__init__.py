"""The Tier II DQN on RLlib's new API stack: RLlib's DQN over a run of K >= 1 members, flat
transition replays, and one stacked Learner step for every member.

    dqn.py                               ManagerDQN: RLlib's DQN, the members' replays in its training step
    members.py                           StackPlan, MemberReplays: modules per member and unit, their replays
    replay.py                            TransitionReplay: n-step transitions in NumPy ring buffers
    torch/dqn_loss.py                    dqn_losses: RLlib's DQN loss over any leading axes
    torch/set_q.py                       SetDQNTorchRLModule: a Q-network over the workers as a set
    torch/stacked_q.py                   stack_modules, stacked_q: K Q-networks as stacked tensors
    torch/stacked_dqn_torch_learner.py   StackedDQNTorchLearner: RLlib's DQN Learner, all members in one step
"""
