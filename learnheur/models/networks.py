"""Cost-to-go networks. Each maps the domain encoder's tensors to one value per state."""

from __future__ import annotations

import torch
from torch import nn

__all__ = ["PaperCNN"]


class PaperCNN(nn.Module):
    """The network of Ajanović et al. (their Table "Model Architecture"), for 30 x 30 maps.

    Six 3x3 convolutions with dilations 1, 2, 4, 8, 1, 1 and 4, 8, 16, 32, 64, 1 channels; average pools
    of 4, 2 and 2 after the last three (30 -> 7 -> 3 -> 1); SELU after every layer but the output;
    variance-scaling (He) initialisation. Input ``(n, 3, 30, 30)`` (obstacles, current node, goal),
    output ``(n,)``.

    The pools tie it to 30 x 30: any other input size is a :class:`ValueError`, never a silent reshape.
    """

    input_size = (30, 30)

    def __init__(self, in_channels: int = 3):
        super().__init__()
        self.in_channels = in_channels
        spec = [(in_channels, 4, 1), (4, 8, 2), (8, 16, 4), (16, 32, 8), (32, 64, 1), (64, 1, 1)]
        self.convs = nn.ModuleList(nn.Conv2d(i, o, 3, padding=d, dilation=d) for i, o, d in spec)
        self.pools = {3: 4, 4: 2, 5: 2}
        self.act = nn.SELU()
        for conv in self.convs:
            nn.init.kaiming_normal_(conv.weight, mode="fan_in", nonlinearity="relu")
            nn.init.zeros_(conv.bias)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.ndim != 4 or x.shape[1] != self.in_channels or tuple(x.shape[-2:]) != self.input_size:
            raise ValueError(
                f"paper-cnn takes (n, {self.in_channels}, 30, 30) inputs (its pools fix the map size), "
                f"got {tuple(x.shape)}"
            )
        last = len(self.convs) - 1
        for i, conv in enumerate(self.convs):
            x = conv(x)
            if i in self.pools:
                x = nn.functional.avg_pool2d(x, self.pools[i])
            if i != last:
                x = self.act(x)
        return x.reshape(x.shape[0])
