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

__all__ = ["NORMS", "PARAMS", "FieldCNN", "FieldUNet", "fused_for_inference"]

PARAMS = ("factor", "ratio", "absolute")


class _Block(nn.Module):
    def __init__(self, width: int, dilation: int, norm: str = "none"):
        super().__init__()
        self.conv = nn.Conv2d(width, width, 3, padding=dilation, dilation=dilation)
        self.norm = _norm(norm, width)
        self.act = nn.SiLU()

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.act(self.norm(self.conv(x)))


def fused_for_inference(model: nn.Module) -> nn.Module:
    """``model`` in inference mode with every batch normalisation folded into the convolution before
    it (a copy; the original is untouched): the same field up to float rounding, one pass over the
    activations fewer per block. In inference mode batch normalisation is a fixed per-channel affine
    map, so ``conv`` then ``norm`` is one convolution with scaled weights and a shifted bias."""
    import copy

    from torch.nn.utils.fusion import fuse_conv_bn_eval

    out = copy.deepcopy(model).eval()
    for block in out.modules():
        if isinstance(block, _Block) and isinstance(block.norm, nn.BatchNorm2d):
            block.conv = fuse_conv_bn_eval(block.conv, block.norm)
            block.norm = nn.Identity()
    return out


#: Normalisation inside each residual block: ``"batch"`` (batch statistics in training, running
#: ones at inference, so a field never depends on the rest of its batch or on the map's size),
#: ``"group"`` (per map: 8 groups of channels) or ``"none"``.
NORMS = ("none", "batch", "group")


def _check_norm(norm: str) -> str:
    if norm not in NORMS:
        raise ValueError(f"norm must be one of {', '.join(NORMS)}, got {norm!r}")
    return norm


def _norm(norm: str, width: int) -> nn.Module:
    if _check_norm(norm) == "batch":
        return nn.BatchNorm2d(width)
    if norm == "group":
        return nn.GroupNorm(min(8, width // 4) or 1, width)
    return nn.Identity()


class FieldCNN(nn.Module):
    """A fully convolutional cost-to-go field: residual 3x3 convolutions with growing dilations.

    Input ``x`` ``(n, C, H, W)`` from the domain's field encoder and ``h_adm`` ``(n, V, H, W)`` (the
    admissible bound from every state slot to the goal); output ``(n, V, H, W)`` in cost units.
    Dilations 1, 2, 4, 8, 16 (twice by default) give a receptive field of 125 cells, so every cell of
    a 30x30 or 64x64 map sees the goal and the obstacles between. ``norm`` as for
    :class:`FieldUNet`, but off by default (the ``reproduce`` row's setting).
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
        norm: str = "none",
        see_base: bool = False,
    ):
        super().__init__()
        _setup(self, in_channels, values_per_cell, param, scale, see_base)
        self.norm = _check_norm(norm)
        self.stem = nn.Conv2d(_stem_channels(self), width, 3, padding=1)
        self.blocks = nn.Sequential(*(_Block(width, d, norm) for d in dilations))
        self.head = nn.Conv2d(width, self.values_per_cell, 1)
        _init_head(self.head, param)

    def forward(self, x: torch.Tensor, h_adm: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"field-cnn takes (n, {self.in_channels}, H, W) inputs, got {tuple(x.shape)}")
        z = self.head(self.blocks(nn.functional.silu(self.stem(_with_base(self, x, h_adm)))))
        return _output(self, z, h_adm)


def _setup(
    model: nn.Module, in_channels: int, values_per_cell: int, param: str, scale: float, see_base: bool = False
) -> None:
    """The attributes every field model shares (checked parametrisation, the ``scale`` buffer)."""
    if param not in PARAMS:
        raise ValueError(f"param must be one of {', '.join(PARAMS)}, got {param!r}")
    model.in_channels = int(in_channels)
    model.values_per_cell = int(values_per_cell)
    model.param = param
    model.see_base = bool(see_base)
    model.register_buffer("scale", torch.tensor(float(scale)))


def _stem_channels(model: nn.Module) -> int:
    """Input channels of the first convolution: the encoder's, plus one per field slot with ``see_base``."""
    return model.in_channels + (model.values_per_cell if model.see_base else 0)


def _with_base(model: nn.Module, x: torch.Tensor, base: torch.Tensor) -> torch.Tensor:
    """``x``, and with ``see_base`` the bound the output builds on, ``log(1 + base)`` per slot (0 where
    no state exists), so the network sees the value it corrects."""
    if not model.see_base:
        return x
    finite = torch.where(torch.isfinite(base), base, torch.zeros_like(base))
    return torch.cat([x, torch.log1p(finite.clamp_min(0)).to(x.dtype)], dim=1)


def _output(model: nn.Module, z: torch.Tensor, h_adm: torch.Tensor) -> torch.Tensor:
    """The parametrised output of a field model from its raw head ``z``.

    Without autograd (inference) the same values come from fewer passes over the ``(n, V, H, W)``
    output: ``z`` in the layout of ``h_adm`` (a channels-last head against a contiguous bound made
    every elementwise operation a strided one), one ``nan_to_num`` for the ``where`` over
    ``isfinite``, and in-place arithmetic: about 1.5x faster on a 208x256 box of 25 slots, the same floats.
    """
    if not torch.is_grad_enabled() and model.param != "absolute" and h_adm.dtype == z.dtype:
        s = nn.functional.softplus(z.contiguous() if h_adm.is_contiguous() else z)
        finite = torch.nan_to_num(h_adm, nan=0.0, posinf=0.0, neginf=0.0)
        if model.param == "factor":
            s.add_(1.0)
        return s.mul_(finite)
    s = nn.functional.softplus(z)
    finite = torch.where(torch.isfinite(h_adm), h_adm, torch.zeros_like(h_adm))
    if model.param == "factor":
        return finite * (1.0 + s)
    if model.param == "ratio":
        return finite * s
    return model.scale * s


def _init_head(head: nn.Conv2d, param: str) -> None:
    # Start near the admissible bound from above (factor 1.1, ratio 1.1, or the mean cost): a start
    # that over-estimates everywhere drives softplus into its flat region under the asymmetric loss.
    start = {"factor": 0.1, "ratio": 1.1, "absolute": 1.0}[param]
    nn.init.zeros_(head.weight)
    nn.init.constant_(head.bias, math.log(math.expm1(start)))


class FieldUNet(nn.Module):
    """A multi-scale (U-Net) cost-to-go field: residual blocks at full, 1/2, 1/4 and 1/8 resolution.

    Same inputs, outputs and parametrisations as :class:`FieldCNN`. Each level halves the resolution
    with a stride-2 convolution and doubles the width (up to ``4 * width``); the decoder upsamples and
    adds the skip connection. Most of the capacity sits at the coarse levels, where it is cheap, and the
    coarsest level sees the whole of a 30x30 or 64x64 map. Inputs of any size are padded to a multiple
    of 8 with obstacles (so padding reads as walls) and the output is cropped back: it runs on map
    sizes it was not trained on.

    ``norm`` (:data:`NORMS`) normalises inside each residual block. Batch normalisation, the
    default, trains the same U-Net to half the loss in the same steps (held-out loss 97 against 190
    after 3600 steps on D_PHS 40,000; see the README). In inference mode it is a fixed per-channel
    affine map, so the field of a map depends neither on its batch nor on the map's size.
    Checkpoints made before the option existed load with ``norm="none"``.

    ``see_base=True`` adds ``log(1 + base)`` of every field slot to the input (the bound the output
    multiplies, :meth:`~learnheur.domain.Domain.base_fields`): a kinodynamic lattice's slots differ
    by velocity, and the encoder's image alone does not show the network how.
    """

    field_model = True

    def __init__(
        self,
        in_channels: int,
        values_per_cell: int = 1,
        *,
        width: int = 16,
        depth: int = 3,
        blocks: int = 2,
        param: str = "factor",
        scale: float = 1.0,
        obstacle_channel: int = 0,
        norm: str = "batch",
        see_base: bool = False,
    ):
        super().__init__()
        _setup(self, in_channels, values_per_cell, param, scale, see_base)
        self.norm = _check_norm(norm)
        self.depth = int(depth)
        self.obstacle_channel = int(obstacle_channel)
        widths = [width * min(2**i, 4) for i in range(self.depth + 1)]
        self.stem = nn.Conv2d(_stem_channels(self), widths[0], 3, padding=1)
        self.enc = nn.ModuleList(
            nn.Sequential(*(_Block(widths[i], 1 if i < self.depth else 1 + j, norm) for j in range(blocks)))
            for i in range(self.depth + 1)
        )
        self.down = nn.ModuleList(
            nn.Conv2d(widths[i], widths[i + 1], 3, stride=2, padding=1) for i in range(self.depth)
        )
        self.up = nn.ModuleList(nn.Conv2d(widths[i + 1], widths[i], 1) for i in range(self.depth))
        self.dec = nn.ModuleList(
            nn.Sequential(*(_Block(widths[i], 1, norm) for _ in range(blocks))) for i in range(self.depth)
        )
        self.head = nn.Conv2d(widths[0], self.values_per_cell, 1)
        _init_head(self.head, param)

    def forward(self, x: torch.Tensor, h_adm: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels:
            raise ValueError(f"field-unet takes (n, {self.in_channels}, H, W) inputs, got {tuple(x.shape)}")
        h, w = x.shape[-2:]
        m = 2**self.depth
        ph, pw = (-h) % m, (-w) % m
        x = _with_base(self, x, h_adm)
        if ph or pw:
            pad = torch.zeros(x.shape[0], x.shape[1], h + ph, w + pw, dtype=x.dtype, device=x.device)
            pad[:, self.obstacle_channel] = 1.0
            pad[:, :, :h, :w] = x
            x = pad
        y = nn.functional.silu(self.stem(x))
        skips = []
        for i in range(self.depth):
            y = self.enc[i](y)
            skips.append(y)
            y = nn.functional.silu(self.down[i](y))
        y = self.enc[self.depth](y)
        for i in reversed(range(self.depth)):
            y = nn.functional.interpolate(self.up[i](y), size=skips[i].shape[-2:], mode="nearest")
            y = self.dec[i](y + skips[i])
        z = self.head(y)[:, :, :h, :w]
        return _output(self, z, h_adm)
