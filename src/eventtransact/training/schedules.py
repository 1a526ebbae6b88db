"""Learning-rate schedules."""

from __future__ import annotations

import math

import torch


def warmup_cosine_factor(step: int, warmup_steps: int, total_steps: int, min_ratio: float = 0.0) -> float:
    """Linear warm-up from ~0 to 1 over ``warmup_steps``, then cosine from 1 to ``min_ratio``."""
    if warmup_steps > 0 and step < warmup_steps:
        return (step + 1) / warmup_steps
    rest = max(1, total_steps - warmup_steps)
    progress = min(1.0, (step - warmup_steps) / rest)
    return min_ratio + (1.0 - min_ratio) * 0.5 * (1.0 + math.cos(math.pi * progress))


class WarmupCosineLR(torch.optim.lr_scheduler.LambdaLR):
    """Per-step linear warm-up then cosine decay (the paper: 10 warm-up epochs, then 90 of cosine)."""

    def __init__(self, optimizer: torch.optim.Optimizer, warmup_steps: int, total_steps: int, min_ratio: float = 0.0):
        if total_steps < 1 or warmup_steps < 0:
            raise ValueError(f"need total_steps >= 1 and warmup_steps >= 0, got {total_steps} and {warmup_steps}")
        self.warmup_steps, self.total_steps, self.min_ratio = warmup_steps, total_steps, min_ratio
        super().__init__(optimizer, lambda s: warmup_cosine_factor(s, warmup_steps, total_steps, min_ratio))


def ramp(value: float, warmup_epochs: float, epoch_progress: float) -> float:
    """``value`` reached linearly over the first ``warmup_epochs`` epochs (``epoch_progress``: epochs done,
    fractional); ``warmup_epochs = 0``: ``value`` from the start."""
    if warmup_epochs <= 0:
        return float(value)
    return float(value) * min(1.0, max(0.0, epoch_progress) / warmup_epochs)
