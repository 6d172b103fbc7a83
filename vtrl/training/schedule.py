"""Learning-rate schedule: linear warm-up, then cosine decay to ``final_fraction`` of the peak."""

from __future__ import annotations

import math


def warmup_cosine(step: int, total: int, warmup: int, final_fraction: float = 0.1) -> float:
    """Multiplier of the peak learning rate at ``step`` (0-based) of ``total``; stateless, so a resumed
    run needs nothing but the step."""
    if step < warmup:
        return (step + 1) / warmup
    progress = min(1.0, (step - warmup) / max(1, total - warmup))
    return final_fraction + (1.0 - final_fraction) * 0.5 * (1.0 + math.cos(math.pi * progress))
