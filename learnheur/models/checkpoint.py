"""Checkpoints: weights plus the metadata that says what they may be used with.

A checkpoint is a ``torch.save`` of plain data (tensors, numbers, strings, lists, dicts) and is loaded
with ``weights_only=True``: loading one never executes pickled code.
"""

from __future__ import annotations

import hashlib
import io
import os
from pathlib import Path
from typing import Any

import torch

import learnheur
from learnheur._io import atomic_write, file_sha256
from learnheur.domain import Domain

__all__ = [
    "CHECKPOINT_FORMAT",
    "CheckpointError",
    "check_compatible",
    "checksum_path",
    "load_checkpoint",
    "save_checkpoint",
]

CHECKPOINT_FORMAT = "learnheur-checkpoint"
CHECKPOINT_VERSION = 1


class CheckpointError(ValueError):
    """A checkpoint that is unreadable, or made for another domain, map size or encoder."""


#: Keys every checkpoint's metadata holds (a checkpoint lacking one is refused, naming it).
METADATA_KEYS = ("domain", "encoder_kind", "encoder", "input_shape", "model", "target")


def checksum_path(path: str | os.PathLike) -> Path:
    """The SHA-256 file written beside a checkpoint (``model.pt.sha256``)."""
    return Path(f"{path}.sha256")


def save_checkpoint(path: str | os.PathLike, metadata: dict[str, Any], state: dict[str, Any]) -> None:
    """Write ``{"format", "metadata", **state}`` atomically, and its SHA-256 beside it."""
    buf = io.BytesIO()
    torch.save(
        {"format": CHECKPOINT_FORMAT, "format_version": CHECKPOINT_VERSION, "metadata": metadata, **state},
        buf,
    )
    data = buf.getvalue()
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    with atomic_write(checksum_path(path), "w") as fh:
        fh.write(hashlib.sha256(data).hexdigest() + "\n")


def checkpoint_path(ref: str | os.PathLike) -> Path:
    """The path a checkpoint reference names: ``"pretrained:NAME"`` is the run folder of a model
    shipped with learnheur (:func:`learnheur.pretrained.path`; a :class:`CheckpointError` naming the
    shipped ones if there is no such model), anything else a path as given."""
    from learnheur import pretrained

    name = pretrained.name_of(ref)
    if name is None:
        return Path(ref)
    try:
        return pretrained.path(name)
    except ValueError as exc:
        raise CheckpointError(f"{ref}: {exc}") from None


def load_checkpoint(
    path: str | os.PathLike, *, domain: Domain | None = None, map_location: str = "cpu"
) -> dict[str, Any]:
    """Load a checkpoint file, ``model.pt`` of a training run folder, or a shipped model
    (``"pretrained:NAME"``); check it against ``domain``."""
    path = checkpoint_path(path)
    if path.is_dir():
        path = path / "model.pt"
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint (train one with 'learnheur train')")
    _verify_checksum(path)
    try:
        ckpt = torch.load(path, map_location=map_location, weights_only=True)
    except Exception:  # noqa: BLE001 - any unpickling failure means the same to the user
        # torch's own message advises weights_only=False: advice a loader that refuses pickles on
        # purpose must never pass on.
        raise CheckpointError(
            f"{path} is not a learnheur checkpoint (it does not read as weights-only torch data)"
        ) from None
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise CheckpointError(f"{path} is not a learnheur checkpoint (no learnheur format marker)")
    if ckpt.get("format_version") != CHECKPOINT_VERSION:
        raise CheckpointError(
            f"{path}: checkpoint format version {ckpt.get('format_version')!r}, this learnheur reads "
            f"{CHECKPOINT_VERSION}"
        )
    meta = ckpt.get("metadata")
    missing = [k for k in METADATA_KEYS if not isinstance(meta, dict) or k not in meta]
    if missing:
        raise CheckpointError(f"{path}: checkpoint metadata lacks {', '.join(missing)}")
    ckpt["path"] = str(path)
    if domain is not None:
        check_compatible(ckpt["metadata"], domain, where=str(path))
    return ckpt


def _verify_checksum(path: Path) -> None:
    """Refuse a checkpoint whose bytes differ from the SHA-256 written beside it (checkpoints saved
    before checksums existed have none and load as they are)."""
    sidecar = checksum_path(path)
    if not sidecar.is_file():
        return
    if file_sha256(path) != sidecar.read_text().strip():
        raise CheckpointError(
            f"{path} does not match its checksum {sidecar.name} (changed or damaged since it was saved): "
            "retrain, or restore the file"
        )


def check_compatible(metadata: dict[str, Any], domain: Domain, *, where: str = "checkpoint") -> None:
    """Raise :class:`CheckpointError` saying what differs if ``metadata`` was made for another setting."""
    diffs = setting_diffs(metadata, domain, where=where)
    if diffs:
        raise CheckpointError(
            f"{where} was trained for another setting: " + "; ".join(diffs) + " (checkpoint vs domain)"
        )


def setting_diffs(metadata: dict[str, Any], domain: Domain, *, where: str = "checkpoint") -> list[str]:
    """What differs between the setting ``metadata`` records (:func:`base_metadata`: domain id and
    encoder) and ``domain``'s, one ``"what A vs B"`` a difference; a :class:`CheckpointError` if
    ``domain`` has no encoder of that kind."""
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
    return diffs


def base_metadata(domain: Domain, *, kind: str = "state") -> dict[str, Any]:
    return {
        "learnheur_version": learnheur.__version__,
        "domain": {"id": domain.id, "params": domain.params()},
        "encoder_kind": kind,
        "encoder": domain.field_encoder_info() if kind == "field" else domain.encoder_info(),
    }
