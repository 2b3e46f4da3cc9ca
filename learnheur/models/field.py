"""Map-shaped cost-to-go models: one forward pass gives a value for every state of a map.

The paper's network sees the whole map once *per state*; scoring a 30x30 map costs hundreds of
passes. A map-shaped model takes the context and the goal once (the domain's
:meth:`~learnheur.domain.Domain.encode_fields`) and returns a field of shape ``(V, H, W)``: ``V``
values per cell (one for a grid, one per velocity for a kinodynamic lattice), indexed by
:meth:`~learnheur.domain.Domain.field_index`. It is fully convolutional, so it runs on map sizes it
was not trained on.

Output parametrisations (``param``), chosen per run and recorded in the checkpoint:

* ``"factor"``: ``h = h_adm * (1 + softplus(z))``, a correction factor >= 1 on the admissible
  bound (as TransPath does). Never below ``h_adm``, so clipping to ``[h_adm, eps * h_adm]`` only
  ever cuts it from above.
* ``"ratio"``: ``h = h_adm * softplus(z)``, the cost over ``h_adm``.
* ``"absolute"``: ``h = scale * softplus(z)``, the cost itself (``scale`` = mean training target).
"""

from __future__ import annotations

import math

import torch
from torch import nn

__all__ = ["PARAMS", "FieldCNN"]

PARAMS = ("factor", "ratio", "absolute")


class _Block(nn.Module):
    def __init__(self, width: int, dilation: int):
        super().__init__()
        self.conv = nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation)
        self.act = nn.SiLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.act(self.conv(x))


class FieldCNN(nn.Module):
    """A fully convolutional cost-to-go field: residual 3x3 convolutions with growing dilations.

    Input ``x`` ``(n, C, H, W)`` from the domain's field encoder and ``h_adm`` ``(n, V, H, W)`` (the
    admissible bound from every state slot to the goal); output ``(n, V, H, W)`` in cost units.
    Dilations 1, 2, 4, 8, 16 (twice by default) give a receptive field of 125 cells, so every cell of
    a 30x30 or 64x64 map sees the goal and the obstacles between.
    """

    field_model = True

    def __init__(
        self,
        in_channels: int,
        values_per_cell: int = 1,
        *,
        width: int = 24,
        dilations: tuple[int, ...] = (1, 2, 4, 8, 16, 1, 2, 4, 8, 16),
        param: str = "factor",
        scale: float = 1.0,
    ):
        super().__init__()
        if param not in PARAMS:
            raise ValueError(f"param must be one of {', '.join(PARAMS)}, got {param!r}")
        self.in_channels = int(in_channels)
        self.values_per_cell = int(values_per_cell)
        self.param = param
        self.register_buffer("scale", torch.tensor(float(scale)))
        self.stem = nn.Conv2d(self.in_channels, width, 3, padding=1)
        self.blocks = nn.Sequential(*(_Block(width, d) for d in dilations))
        self.head = nn.Conv2d(width, self.values_per_cell, 1)
        # Start near the admissible bound from above (factor 1.1, ratio 1.1, or the mean cost): a start
        # that over-estimates everywhere drives softplus into its flat region under the asymmetric loss.
        start = {"factor": 0.1, "ratio": 1.1, "absolute": 1.0}[param]
        nn.init.zeros_(self.head.weight)
        nn.init.constant_(self.head.bias, math.log(math.expm1(start)))

    def forward(self, x: torch.Tensor, h_adm: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"field-cnn takes (n, {self.in_channels}, H, W) inputs, got {tuple(x.shape)}")
        z = self.head(self.blocks(nn.functional.silu(self.stem(x))))
        s = nn.functional.softplus(z)
        finite = torch.where(torch.isfinite(h_adm), h_adm, torch.zeros_like(h_adm))
        if self.param == "factor":
            return finite * (1.0 + s)
        if self.param == "ratio":
            return finite * s
        return self.scale * s
