"""Independent world streams: one generator per (run seed, sub-env).

Tier I's batched runner and Tier II's vector env draw every training game's world seed from a
generator of their sub-env. Seeding sub-env i with ``seed + i`` makes runs ``seed`` and
``seed + 1`` share all but one of their streams; instead sub-env i of a run seeded ``entropy``
uses child i of ``numpy.random.SeedSequence(entropy)``, so distinct runs (and distinct sub-envs
of one run) never share a stream. Child i does not depend on how many sub-envs there are.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def spawn_generators(entropy: int | Sequence[int], n: int) -> list[np.random.Generator]:
    """``n`` generators, the i-th from ``SeedSequence(entropy).spawn(n)[i]``."""
    return [np.random.Generator(np.random.PCG64(child)) for child in np.random.SeedSequence(entropy).spawn(n)]


# Held-out seeds, one base per purpose (design.md §8). Tier I's training games draw their seeds
# below TIER1_EVAL_SEED_BASE and the workers' held-out games (resource value) start there; Tier
# II's training worlds draw theirs below EVAL_SEED_BASE and every manager evaluation starts there.
TIER1_EVAL_SEED_BASE = 500_000_000
EVAL_SEED_BASE = 10**9
TRAIN_SEED_LIMIT = EVAL_SEED_BASE


def draw_seed(seed: int, draw: int) -> int:
    """Training seed ``seed`` of a study at training draw ``draw``: draw 0 keeps it (a one-draw
    study is the study itself); draw k > 0 takes the first word of ``SeedSequence([seed, k])``
    below ``TRAIN_SEED_LIMIT``, so every draw's seed is its own (and its world streams, which
    ``spawn_generators`` draws from it, never meet another draw's). Training worlds draw their
    seeds below the held-out bases whatever the seed, so no draw trains on a held-out game."""
    if draw < 0:
        raise ValueError(f"draw {draw} must be >= 0")
    if draw == 0:
        return int(seed)
    return int(np.random.SeedSequence([int(seed), int(draw)]).generate_state(1, np.uint64)[0] % TRAIN_SEED_LIMIT)
