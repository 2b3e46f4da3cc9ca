"""Losses for cost-to-go regression."""

from __future__ import annotations

import torch

__all__ = ["asymmetric_loss"]


def asymmetric_loss(
    prediction: torch.Tensor, target: torch.Tensor, a: float = -2.5, weight: torch.Tensor | None = None
) -> torch.Tensor:
    """The paper's asymmetric squared error ``mean(e^2 (sign(e) + a)^2)`` with ``e = target - prediction``.

    With ``a < 0`` it punishes **over-estimates** (``prediction > target``, ``e < 0``) more than
    under-estimates: an over-estimate costs ``(a - 1)^2`` per squared unit, an under-estimate
    ``(a + 1)^2``. At the default ``a = -2.5`` that is 12.25 against 2.25, so an over-estimate costs
    5.4 times an under-estimate of the same size, which pushes the learned heuristic towards
    admissibility. ``a = 0`` is plain mean squared error.

    ``weight`` (same shape, optional) gives a weighted mean, e.g. to mask unlabelled cells.
    """
    e = target - prediction
    per = e.square() * (torch.sign(e) + a).square()
    if weight is None:
        return per.mean()
    return (per * weight).sum() / weight.sum().clamp_min(1e-12)
