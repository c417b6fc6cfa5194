"""A Tier I config of a few seconds: the quick profile cut to one iteration."""

from __future__ import annotations

import dataclasses

from rayso.tier1.config import Tier1Config


def tiny_tier1(cfg: Tier1Config | None = None, eval_games: int | None = None, **run) -> Tier1Config:
    """``cfg`` (default: the quick profile) at 4 games on 2 envs with 16-unit nets; ``run``
    overrides ``tier1`` keys, ``eval_games`` the held-out games."""
    cfg = cfg or Tier1Config.load("quick")
    tiny = dataclasses.replace(
        cfg,
        tier1=dataclasses.replace(cfg.tier1, **{"num_envs": 2, "games": 4, **run}),
        ddpg=dataclasses.replace(
            cfg.ddpg,
            actor_hiddens=(16,),
            critic_hiddens=(16,),
            batch_size=32,
            learning_starts=100,
            initial_random_steps=50,
            updates_per_step=0.05,
        ),
    )
    return (
        tiny if eval_games is None else dataclasses.replace(tiny, eval=dataclasses.replace(tiny.eval, games=eval_games))
    )
