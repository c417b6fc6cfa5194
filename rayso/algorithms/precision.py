"""The torch dtype of a learner's hidden-layer matmuls, from its ``precision`` (design.md §2.6).

The rule that picks the precision is ``rayso.common.precision.resolve``; the learners ask this
module only for its dtype, so the choice stays one decision per learner config.
"""

from __future__ import annotations

import torch

from rayso.common.precision import resolve


def precision_dtype(precision: str, validated: bool = False) -> torch.dtype:
    """``torch.bfloat16`` where ``precision`` resolves to bf16, else ``torch.float32``."""
    return torch.bfloat16 if resolve(precision, validated)[0] == "bf16" else torch.float32
