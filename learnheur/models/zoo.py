"""Model names the CLI and checkpoints use, mapped explicitly to their builders (no getattr on strings)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from torch import nn

from learnheur.models.field import FieldCNN, FieldUNet
from learnheur.models.networks import PaperCNN

__all__ = ["MODELS", "MODEL_KINDS", "build_model"]

#: name -> builder taking the encoder's input shape and the model's own parameters. Per-state models
#: get the per-state input shape ``(C, H, W)``; map-shaped ("field") models get
#: ``(C, values_per_cell)`` (they take any map size).
MODELS: dict[str, Callable[..., nn.Module]] = {
    "paper-cnn": lambda input_shape, **params: PaperCNN(in_channels=int(input_shape[0]), **params),
    "field-cnn": lambda input_shape, **params: FieldCNN(
        in_channels=int(input_shape[0]), values_per_cell=int(input_shape[1]), **params
    ),
    "field-unet": lambda input_shape, **params: FieldUNet(
        in_channels=int(input_shape[0]), values_per_cell=int(input_shape[1]), **params
    ),
}
#: ``"state"``: one value per encoded state; ``"field"``: one forward pass per (context, goal).
MODEL_KINDS: dict[str, str] = {"paper-cnn": "state", "field-cnn": "field", "field-unet": "field"}


def build_model(name: str, input_shape: tuple[int, ...], **params: Any) -> nn.Module:
    """Build model ``name`` for inputs of ``input_shape`` (per state, channels first)."""
    try:
        builder = MODELS[name]
    except KeyError:
        raise ValueError(f"unknown model {name!r}; choose one of {', '.join(MODELS)}") from None
    model = builder(tuple(input_shape), **params)
    expected = getattr(model, "input_size", None)
    if expected is not None and tuple(input_shape[-2:]) != tuple(expected):
        raise ValueError(
            f"model {name!r} only takes {expected[0]}x{expected[1]} maps (its architecture fixes the size), "
            f"but the domain encodes {input_shape[-2]}x{input_shape[-1]}"
        )
    return model
