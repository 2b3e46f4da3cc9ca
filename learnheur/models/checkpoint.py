"""Checkpoints: weights plus the metadata that says what they may be used with.

A checkpoint is a ``torch.save`` of plain data (tensors, numbers, strings, lists, dicts) and is loaded
with ``weights_only=True``: loading one never executes pickled code.
"""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import torch

import learnheur
from learnheur._io import atomic_write
from learnheur.domain import Domain

__all__ = ["CHECKPOINT_FORMAT", "CheckpointError", "check_compatible", "load_checkpoint", "save_checkpoint"]

CHECKPOINT_FORMAT = "learnheur-checkpoint"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is unreadable, or made for another domain, map size or encoder."""


def save_checkpoint(path: str | os.PathLike, metadata: dict[str, Any], state: dict[str, Any]) -> None:
    """Write ``{"format", "metadata", **state}`` atomically."""
    buf = io.BytesIO()
    torch.save(
        {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "metadata": metadata, **state},
        buf,
    )
    with atomic_write(path, "wb") as fh:
        fh.write(buf.getvalue())


def load_checkpoint(
    path: str | os.PathLike, *, domain: Domain | None = None, map_location: str = "cpu"
) -> dict[str, Any]:
    """Load a checkpoint file, or ``model.pt`` of a training run folder; check it against ``domain``."""
    path = Path(path)
    if path.is_dir():
        path = path / "model.pt"
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint (train one with 'learnheur train')")
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception as exc:  # noqa: BLE001 - any unpickling failure means the same to the user
        raise CheckpointError(f"{path}: not a loadable learnheur checkpoint: {exc}") from exc
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path}: not a learnheur checkpoint")
    if ckpt.get("format_version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format {ckpt.get('format_version')}, this learnheur reads {CHECKPOINT_VERSION}"
        )
    ckpt["path"] = str(path)
    if domain is not None:
        check_compatible(ckpt["metadata"], domain, where=str(path))
    return ckpt


def check_compatible(metadata: dict[str, Any], domain: Domain, *, where: str = "checkpoint") -> None:
    """Raise :class:`CheckpointError` saying what differs if ``metadata`` was made for another setting."""
    diffs = []
    if metadata["domain"]["id"] != domain.id:
        diffs.append(f"domain {metadata['domain']['id']!r} vs {domain.id!r}")
    field = metadata.get("encoder_kind") == "field"
    try:
        enc = domain.field_encoder_info() if field else domain.encoder_info()
    except NotImplementedError:
        raise CheckpointError(
            f"{where}: domain {domain.id!r} has no encoder, so no learned model can serve it"
        ) from None
    saved = metadata["encoder"]
    for key in sorted(set(saved) | set(enc)):
        if saved.get(key) != enc.get(key):
            label = "map size / input shape" if key == "shape" else f"encoder {key}"
            diffs.append(f"{label} {saved.get(key)!r} vs {enc.get(key)!r}")
    if diffs:
        raise CheckpointError(
            f"{where} was trained for another setting: " + "; ".join(diffs) + " (checkpoint vs domain)"
        )


def base_metadata(domain: Domain, *, kind: str = "state") -> dict[str, Any]:
    return {
        "learnheur_version": learnheur.__version__,
        "domain": {"id": domain.id, "params": domain.params()},
        "encoder_kind": kind,
        "encoder": domain.field_encoder_info() if kind == "field" else domain.encoder_info(),
    }
