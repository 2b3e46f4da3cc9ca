"""Calibration records: the inflation factor chosen for a checkpoint, stored beside it.

:func:`learnheur.experiments.calibrate.calibrate_inflation` chooses the factor by search on held-out
scenarios; this module owns the record itself, so that heuristics can read it without depending on
the experiment code. A record is bound to the exact bytes of its checkpoint (SHA-256) and refused
for any other.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any

from learnheur._io import file_sha256, read_json, write_json_atomic

__all__ = ["HEURISTIC_FILE", "CalibrationError", "calibration_path", "load_calibration", "save_calibration"]

#: A run's record of how ``LearnedHeuristic(run)`` uses it: ``{"inflation", "symmetrize", "factor"}``,
#: written by training when it calibrates the run.
HEURISTIC_FILE = "heuristic.json"


class CalibrationError(ValueError):
    """A calibration file that is missing, unreadable or made for another checkpoint."""


def _model_file(checkpoint: str | os.PathLike) -> Path:
    path = Path(checkpoint)
    return path / "model.pt" if path.is_dir() else path


def calibration_path(checkpoint: str | os.PathLike, *, symmetrize: bool = False, clip: str = "h_adm") -> Path:
    """Where the calibration of ``checkpoint`` lives: ``calibration.json`` in a run folder, or
    ``<name>.calibration.json`` beside a checkpoint file; ``calibration-d4.json`` (``<name>.calibration-d4.json``)
    for the symmetrized heuristic (``LearnedHeuristic(symmetrize=True)``), whose field differs, and
    ``-base`` before ``.json`` for the clip to the field's base (``LearnedHeuristic(clip="base")``)."""
    path = Path(checkpoint)
    name = "calibration" + ("-d4" if symmetrize else "") + ("-base" if clip == "base" else "") + ".json"
    if path.is_dir():
        return path / name
    return path.with_name(f"{path.stem}.{name}")


def refuse_shipped(checkpoint: str | os.PathLike) -> None:
    """A :class:`CalibrationError` for a shipped model's name: its calibration is part of the package."""
    from learnheur import pretrained

    name = pretrained.name_of(checkpoint)
    if name is not None:
        raise CalibrationError(
            f"{checkpoint} is shipped with learnheur and read-only: copy its folder "
            f"(learnheur.pretrained.path({name!r})) and calibrate the copy"
        )


def save_calibration(checkpoint: str | os.PathLike, result: dict[str, Any]) -> Path:
    """Write ``result`` (from :func:`calibrate_inflation`) beside ``checkpoint``, atomically, bound to
    the checkpoint's SHA-256. Returns the file written. A shipped model (``"pretrained:NAME"``) is
    read-only: calibrate a copy of its folder instead."""
    refuse_shipped(checkpoint)
    model = _model_file(checkpoint)
    if not model.is_file():
        raise CalibrationError(f"{model}: no such checkpoint")
    out = calibration_path(
        checkpoint, symmetrize=bool(result.get("symmetrize", False)), clip=result.get("clip", "h_adm")
    )
    write_json_atomic(out, {**result, "checkpoint_sha256": file_sha256(model)})
    return out


def load_calibration(
    checkpoint: str | os.PathLike, *, symmetrize: bool = False, clip: str = "h_adm"
) -> dict[str, Any]:
    """The calibration saved for ``checkpoint`` (its symmetrized heuristic's with ``symmetrize``, the
    one clipped to the field's base with ``clip="base"``); :class:`CalibrationError` if there is none,
    it is unreadable, or the checkpoint's bytes changed since (retrained or replaced)."""
    path = calibration_path(checkpoint, symmetrize=symmetrize, clip=clip)
    if not path.is_file():
        what, flag = (" symmetrized", " --symmetrize") if symmetrize else ("", "")
        raise CalibrationError(
            f"{path}: no calibration for {checkpoint}{what} "
            f"(run 'learnheur calibrate --checkpoint {checkpoint}{flag}')"
        )
    try:
        cal = read_json(path)
        factor = float(cal["factor"])
        sha = cal["checkpoint_sha256"]
    except (ValueError, KeyError, TypeError) as exc:
        raise CalibrationError(f"{path}: not a learnheur calibration file ({exc})") from exc
    if sha != file_sha256(_model_file(checkpoint)):
        raise CalibrationError(
            f"{path} was made for another version of {_model_file(checkpoint)} (the checkpoint changed since): "
            "calibrate again"
        )
    if not (math.isfinite(factor) and factor > 0):
        raise CalibrationError(f"{path}: factor {factor!r} is not a finite number > 0")
    if bool(cal.get("symmetrize", False)) != bool(symmetrize):
        raise CalibrationError(
            f"{path}: made with symmetrize={cal.get('symmetrize', False)}, asked for {symmetrize}"
        )
    if cal.get("clip", "h_adm") != clip:
        raise CalibrationError(f"{path}: made with clip={cal.get('clip', 'h_adm')!r}, asked for {clip!r}")
    return cal
