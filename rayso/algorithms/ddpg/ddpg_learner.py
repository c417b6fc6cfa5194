"""Metric and output keys of DDPG, shared by the RLModule and the Learner.

The keys are SAC's where the meaning is the same, so RLlib's dashboards read alike.
"""

from ray.rllib.algorithms.sac.sac_learner import (  # noqa: F401  (re-exported)
    QF_LOSS_KEY,
    QF_MAX_KEY,
    QF_MEAN_KEY,
    QF_MIN_KEY,
    QF_PREDS,
    QF_TARGET_NEXT,
    TD_ERROR_MEAN_KEY,
)

# Q(o, mu(o)) with the critic's parameters frozen: the actor's objective.
Q_CURR = "q_curr"
NOISE_SCALE_KEY = "exploration_noise"
