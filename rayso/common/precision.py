"""The one rule that picks a learner's arithmetic precision: ``fp32``, ``bf16`` or ``auto``.

``bf16`` runs only the hidden layers' matmuls in bfloat16; targets, losses, the output layer,
the target-network updates, the optimiser state and the master weights stay fp32 (design.md
§2.6). ``auto`` picks bf16 only where both hold:

* the CPU multiplies bf16 natively (``avx512_bf16`` or ``amx_bf16``): elsewhere bf16 is
  emulated and slower than fp32;
* the recipe's ``bf16_validated`` flag is set: bf16 met the equivalence margins of design.md
  §2.6 for it, over several draws of each precision.

Torch-free (the configs that call it are read by ``rayso --help``).
"""

from __future__ import annotations

from pathlib import Path

PRECISIONS = ("fp32", "bf16", "auto")
NATIVE_BF16_FLAGS = ("avx512_bf16", "amx_bf16")
_CPUINFO = Path("/proc/cpuinfo")


def native_bf16() -> bool:
    """Whether this CPU has native bf16 matmul: its /proc/cpuinfo flags, else torch's own check."""
    if _CPUINFO.is_file():
        for line in _CPUINFO.read_text().splitlines():
            if line.startswith("flags"):
                return any(flag in line.split() for flag in NATIVE_BF16_FLAGS)
    # No /proc/cpuinfo (not Linux): ask oneDNN; torch is imported only on this path.
    import torch

    return bool(torch.backends.mkldnn.is_available() and torch.ops.mkldnn._is_mkldnn_bf16_supported())


def resolve(precision: str, validated: bool) -> tuple[str, str]:
    """``(fp32 | bf16, why)``: the precision a learner runs at, and one line saying why."""
    if precision not in PRECISIONS:
        raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {precision!r}")
    if precision == "bf16" and not native_bf16():
        # Run as asked (a bf16 recipe is reproducible on any CPU), but say what it costs: measured
        # here, a Tier I update ~20x slower than fp32 (docs/performance.md).
        return "bf16", (
            f"bf16 as configured, but this CPU has no native bf16 matmul ({' or '.join(NATIVE_BF16_FLAGS)}): "
            "emulated, many times slower than fp32"
        )
    if precision != "auto":
        return precision, f"{precision} as configured"
    if not native_bf16():
        return "fp32", f"fp32: this CPU has no native bf16 matmul ({' or '.join(NATIVE_BF16_FLAGS)})"
    if not validated:
        return "fp32", "fp32: bf16 not yet validated for this recipe"
    return "bf16", "bf16: native bf16 matmul and bf16 validated for this recipe"
