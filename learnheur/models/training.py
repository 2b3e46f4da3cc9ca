"""Training a cost-to-go model on a dataset: deterministic, resumable, with loss curves on disk.

A run folder holds::

    RUN/checkpoint.pt      latest state (weights, optimizer, step, curves): a run resumes from it
    RUN/model.pt           final weights + metadata (what heuristics load)
    RUN/curves.csv         step, train loss, test loss, ... rewritten atomically at every evaluation
    RUN/summary.json       configuration, sizes, losses and wall-clock of the finished run

Batches are drawn with ``numpy.random.default_rng([seed, step])``: the run is a function of its seed
alone, and an interrupted run resumed from its checkpoint ends with the same weights as one that
never stopped.
"""

from __future__ import annotations

import csv
import dataclasses
import io
import math
import os
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import torch

from learnheur._io import atomic_write, read_json, write_json_atomic
from learnheur._progress import Progress
from learnheur.data.dataset import Dataset, load_dataset, load_manifest
from learnheur.data.fields import FieldInputs, FieldLabels, load_field_data
from learnheur.domain import D4, Domain
from learnheur.heuristics.calibration import HEURISTIC_FILE
from learnheur.models.checkpoint import (
    CheckpointError,
    base_metadata,
    load_checkpoint,
    save_checkpoint,
    setting_diffs,
)
from learnheur.models.losses import asymmetric_loss
from learnheur.models.zoo import MODEL_KINDS, build_model
from learnheur.registry import make

__all__ = ["TrainConfig", "best_constant", "load_model", "resolve_device", "train"]


#: The presets a :class:`TrainConfig` resolves its ``None`` fields with. ``"auto"`` is what the
#: measurements chose (docs/studies/map-shaped-models.md, docs/studies/double-integrator.md): a
#: map-shaped U-Net whenever the domain has a field encoder, augmented and symmetrised where the
#: domain declares the map's symmetries, calibrated at the end. ``"paper"`` is Ajanovic et al.'s:
#: the per-state CNN, 4096 steps of 1024 at a constant rate, nothing added.
PRESETS = ("auto", "paper")

#: Steps, batch size and schedule by model kind, whatever the preset (the paper's for per-state models).
_KIND_DEFAULTS: dict[str, dict[str, Any]] = {
    "state": {"steps": 4096, "batch_size": 1024, "lr_schedule": "constant"},
    "field": {"steps": 3600, "batch_size": 32, "lr_schedule": "cosine"},
}


#: Forward-pass arithmetics a training run may use (:attr:`TrainConfig.precision`).
PRECISIONS = ("fp32", "bf16")


@dataclasses.dataclass
class TrainConfig:
    """Training configuration. Fields left at ``None`` take the ``preset``'s choice for the domain
    (:meth:`resolved`, :data:`PRESETS`); ``preset="paper"`` gives the paper's (Adam, 4096 steps of
    1024, lr 1e-3, a = -2.5, the per-state CNN)."""

    #: ``None``: ``field-unet`` for a domain with a field encoder (``"auto"``), else ``paper-cnn``.
    model: str | None = None
    #: ``None``: 3600 for map-shaped models, 4096 (the paper's) for per-state ones.
    steps: int | None = None
    #: Samples per step (per-state models) or problems per step (map-shaped); ``None``: 1024 or 32.
    batch_size: int | None = None
    lr: float = 1e-3
    loss_a: float = -2.5
    seed: int = 0
    #: Share of the training dataset's *scenarios* held out for the test loss when no test set is given.
    test_fraction: float = 0.1
    eval_every: int = 64
    #: Per-state models: the test loss is computed on at most this many held-out samples (a fixed
    #: subset).
    eval_samples: int = 8192
    #: Map-shaped models: the test loss is computed on at most this many held-out problems (a fixed
    #: subset, every label of each), so that evaluation stays a small part of training on large
    #: datasets (1,000 held-out 64x64 maps at 81 velocities took 20 s an evaluation).
    eval_problems: int = 256
    checkpoint_every: int = 256
    #: Drop upper-bound (OPEN) labels and train on exact ones only.
    exact_only: bool = False
    #: Map-shaped models only: output parametrisation, ``factor``, ``ratio`` or ``absolute``
    #: (:mod:`learnheur.models.field`). For them ``batch_size`` counts problems (images), not samples.
    param: str = "factor"
    #: Learning-rate schedule: ``constant`` (the paper's) or ``cosine`` (from ``lr`` down to 0 at the
    #: last step; a function of the step alone, so a resumed run follows it exactly). ``None``:
    #: cosine for map-shaped models, constant for per-state ones.
    lr_schedule: str | None = None
    #: Keyword arguments of the model's constructor (``{"width": 32}`` for a wider ``field-unet``),
    #: recorded in the checkpoint so that it loads with the same architecture. ``None``: the
    #: constructor's defaults.
    model_params: dict | None = None
    #: Parameters of the dataset's domain to change for this run, ones that leave its labels as they
    #: are (``{"field_base": "any-lane"}`` for ``Highway-v0``: what the field's factor multiplies);
    #: recorded in the checkpoint with the rest of the domain. ``None``: the dataset's domain.
    domain_params: dict | None = None
    #: Map-shaped models on a domain whose ``specs.field_symmetry`` is ``"d4"``: each batch is turned
    #: by one of the 8 rotations and reflections of the map (inputs, ``h_adm``, labels and their mask
    #: alike), drawn from the step's generator; ``"mirror"``: half the batches are mirrored
    #: (:meth:`~learnheur.domain.Domain.mirror_fields`). ``None``: on wherever the domain declares a
    #: symmetry (``"auto"``).
    augment: bool | None = None
    #: ``"auto"`` (what the measurements chose) or ``"paper"`` (the paper's configuration).
    preset: str = "auto"
    #: After training, choose the inflation factor on validation scenarios
    #: (``calibration_scenarios`` problems from ``calibration_seed``, a seed no dataset or test uses)
    #: and record it in the run, so that ``LearnedHeuristic(run)`` applies it. ``None``: on for
    #: map-shaped models under ``"auto"``.
    calibrate: bool | None = None
    calibration_scenarios: int = 100
    calibration_seed: int = 2000
    calibration_eps: float = 2.0
    #: The cost criterion of that calibration, as in :func:`~learnheur.experiments.calibrate.calibrate_inflation`:
    #: ``None`` holds the mean cost to 1.01 x optimal; a level (e.g. 0.9) holds its upper confidence
    #: bound, and with ``calibration_predict`` (a number of problems) the upper prediction bound of
    #: the mean over that many fresh problems.
    calibration_confidence: float | None = None
    calibration_predict: int | None = None
    #: How that bound is taken: ``"normal"`` or ``"bootstrap-t"`` (:func:`~learnheur.experiments.calibrate.cost_ratio_bound`).
    calibration_bound: str = "normal"
    #: What the calibrated heuristic clips the field to (recorded in the run, see
    #: :class:`~learnheur.heuristics.LearnedHeuristic`): ``"h_adm"``, ``"base"`` (the bound the
    #: field builds on), or ``None``: for a map-shaped model whose domain's base is not ``h_adm``
    #: (``field_encoder_info()["base"]``), both are calibrated and the one that expands fewer states
    #: within the cost target is kept; else ``"h_adm"``.
    clip: str | None = None
    #: Average the field over the map's 8 symmetries at inference (recorded in the run); ``None``: on
    #: where the domain declares ``field_symmetry == "d4"`` under ``"auto"``.
    symmetrize: bool | None = None
    #: Fine-tuning: a run folder or checkpoint (``"pretrained:NAME"`` for a shipped model) whose
    #: architecture and weights this run starts from instead of a fresh initialisation. Its model must
    #: be ``model`` (``None`` takes the init's) and its encoder this domain's (name, version and
    #: channels; the map size may differ: map-shaped models are fully convolutional).
    init: str | None = None
    #: Arithmetic of the training step's forward pass: ``"fp32"``, or ``"bf16"`` (``torch.autocast``
    #: to bfloat16: convolutions in bfloat16, the weights, the optimizer and the loss in float32).
    #: On this project's CPU (AVX512-BF16) a 64x64 double-integrator U-Net step took 0.80-0.82x the
    #: time in two runs and 1.10x in a third (``benchmarks/results/training-precision.md``: a small,
    #: unsteady gain on a shared machine); on CUDA it is the usual mixed precision. The
    #: test loss and every later use of the model (inference, calibration) are in float32.
    precision: str = "fp32"

    def resolved(self, domain: Domain) -> TrainConfig:
        """This configuration with every ``None`` replaced by the preset's choice for ``domain``."""
        self.validate()
        model = self.model
        if model is None:
            model = "paper-cnn"
            if self.preset == "auto" and _has_field_encoder(domain):
                model = "field-unet"
        kind = MODEL_KINDS.get(model, "state")
        table = _KIND_DEFAULTS[kind]
        used = domain.specs.field_augment and kind == "field"  # the domain's measured hint
        d4 = domain.specs.field_symmetry == "d4" and used
        symmetric = domain.specs.field_symmetry is not None and used
        auto = self.preset == "auto"
        params = {} if self.model_params is None else self.model_params
        pick = lambda value, default: default if value is None else value  # noqa: E731
        return dataclasses.replace(
            self,
            model=model,
            steps=pick(self.steps, table["steps"]),
            batch_size=pick(self.batch_size, table["batch_size"]),
            lr_schedule=pick(self.lr_schedule, table["lr_schedule"]),
            model_params=dict(params),
            augment=pick(self.augment, auto and symmetric),
            calibrate=pick(self.calibrate, auto and kind == "field"),
            symmetrize=pick(self.symmetrize, auto and d4),
        )

    def validate(self) -> None:
        """Check every option that is set (``None`` ones are the preset's, checked once resolved)."""
        for name in (
            "steps",
            "batch_size",
            "eval_every",
            "eval_samples",
            "eval_problems",
            "checkpoint_every",
            "calibration_scenarios",
        ):
            if getattr(self, name) is not None and getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if self.clip is not None and self.clip not in ("h_adm", "base"):
            raise ValueError(f"clip must be 'h_adm', 'base' or None (choose), got {self.clip!r}")
        if self.calibration_confidence is not None and not 0.5 <= self.calibration_confidence < 1:
            raise ValueError(f"calibration_confidence must be in [0.5, 1), got {self.calibration_confidence}")
        if self.calibration_predict is not None and (
            self.calibration_confidence is None or self.calibration_predict < 1
        ):
            raise ValueError(
                "calibration_predict must be a number of problems >= 1, with a calibration_confidence; "
                f"got {self.calibration_predict} at confidence {self.calibration_confidence}"
            )
        from learnheur.experiments.calibrate import BOUND_METHODS

        if self.calibration_bound not in BOUND_METHODS:
            raise ValueError(
                f"calibration_bound must be {' or '.join(map(repr, BOUND_METHODS))}, got {self.calibration_bound!r}"
            )
        if not (math.isfinite(self.calibration_eps) and self.calibration_eps >= 1):
            raise ValueError(f"calibration_eps must be a finite number >= 1, got {self.calibration_eps}")
        if self.precision not in PRECISIONS:
            raise ValueError(f"precision must be one of {', '.join(PRECISIONS)}, got {self.precision!r}")
        if self.preset not in PRESETS:
            raise ValueError(f"preset must be one of {', '.join(PRESETS)}, got {self.preset!r}")
        if self.lr_schedule not in (None, "constant", "cosine"):
            raise ValueError(f"lr_schedule must be 'constant' or 'cosine', got {self.lr_schedule!r}")
        if not 0 <= self.test_fraction < 1:
            raise ValueError(f"test_fraction must be in [0, 1), got {self.test_fraction}")
        from learnheur.models.field import PARAMS

        if self.param not in PARAMS:
            raise ValueError(f"param must be one of {', '.join(PARAMS)}, got {self.param!r}")
        if self.model_params is not None and not isinstance(self.model_params, dict):
            raise ValueError(
                f"model_params must be a dict of constructor arguments, got {self.model_params!r}"
            )
        reserved = {"param", "scale", "in_channels", "values_per_cell"} & set(self.model_params or {})
        if reserved:
            raise ValueError(
                f"model_params may not set {', '.join(sorted(reserved))}: the training run sets them "
                "(use TrainConfig.param for the parametrisation)"
            )
        if self.symmetrize and self.model is not None and MODEL_KINDS.get(self.model) != "field":
            raise ValueError(f"symmetrize applies to map-shaped models; {self.model} is a per-state model")


def _has_field_encoder(domain: Domain) -> bool:
    try:
        domain.field_encoder_info()
    except NotImplementedError:
        return False
    return True


def resolve_device(device: str) -> torch.device:
    """``"auto"`` -> CUDA when available, else CPU; a CUDA request without CUDA is a clear error."""
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda") and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for, but this torch build sees no CUDA GPU")
    return torch.device(device)


def best_constant(y: np.ndarray, a: float) -> float:
    """The constant prediction with the least asymmetric loss on ``y`` (a baseline any model must beat)."""
    y = np.asarray(y, dtype=np.float64)
    if len(y) == 0:
        return 0.0
    if len(y) > 1_000_000:  # a fixed, evenly strided subset: the optimum moves by far less than a label
        y = y[:: -(-len(y) // 1_000_000)]

    def loss(c: float) -> float:
        e = y - c
        return float(np.mean(e * e * (np.sign(e) + a) ** 2))

    lo, hi = float(y.min()), float(y.max())
    for _ in range(100):  # the loss is convex in c: golden-section search
        m1, m2 = lo + 0.382 * (hi - lo), lo + 0.618 * (hi - lo)
        if loss(m1) < loss(m2):
            hi = m2
        else:
            lo = m1
    return 0.5 * (lo + hi)


class _StateTask:
    """Per-state models: each sample row is one input (the domain's encoder) and one target."""

    kind = "state"

    def __init__(self, domain: Domain, data: Dataset, exact_only: bool):
        self.domain = domain
        self.data = data
        rows = np.flatnonzero(data.exact) if exact_only else np.arange(len(data))
        self.rows = rows
        self.problems = data.num_problems
        self.y = data.cost_to_go[rows].astype(np.float32)  # every label, for the best constant
        self.scale = float(max(np.mean(self.y), 1e-6)) if len(self.y) else 1.0

    def __len__(self) -> int:
        return len(self.rows)

    @staticmethod
    def input_shape(domain: Domain) -> tuple[int, ...]:
        return tuple(domain.encoder_info()["shape"])

    def inputs(self, idx: np.ndarray) -> np.ndarray:
        r = self.rows[idx]
        sp = self.data.sample_problem[r]
        ctx = {k: v[sp] for k, v in self.data.context.items()}
        return self.domain.encode_arrays(ctx, self.data.goal[sp], self.data.state[r])

    def target_metadata(self, scale: float) -> dict[str, Any]:
        return {"transform": "divide", "scale": scale}

    def draw(self, rng: np.random.Generator, batch_size: int) -> np.ndarray:
        return rng.integers(0, len(self), batch_size)

    def loss(self, model, idx, scale, a, dev, memory_format) -> torch.Tensor:
        xb = torch.from_numpy(self.inputs(idx)).to(dev, memory_format=memory_format)
        yb = torch.from_numpy(self.y[idx] / scale).to(dev)
        return asymmetric_loss(model(xb).float(), yb, a)  # float32 loss under bf16 autocast

    def test_set(self, seed: int, limit: int):
        pick = np.sort(np.random.default_rng([seed, 104729]).permutation(len(self))[:limit])
        return torch.from_numpy(self.inputs(pick)), torch.from_numpy(self.y[pick])

    def predict(self, model, test, scale, dev, memory_format) -> tuple[torch.Tensor, torch.Tensor]:
        x, y = test
        preds = []
        for i in range(0, len(x), 2048):
            preds.append(model(x[i : i + 2048].to(dev, memory_format=memory_format)).float().cpu() * scale)
        return torch.cat(preds), y


class _FieldTask:
    """Map-shaped models: each problem is one input image, its labelled states a masked target image.

    Holds the inputs of its problems once (:class:`~learnheur.data.fields.FieldInputs`) and the
    labels as positions (:class:`~learnheur.data.fields.FieldLabels`), where the loss reads the
    predictions; memory grows with the labels, not with ``V H W`` a problem."""

    kind = "field"

    def __init__(
        self,
        domain: Domain,
        inputs: FieldInputs,
        labels: FieldLabels,
        rows: np.ndarray | None = None,
        augment: bool = False,
    ):
        self.domain = domain
        self.augment = bool(augment)
        self.rows = np.arange(labels.num_problems) if rows is None else np.asarray(rows, dtype=np.int64)
        self.inputs, self.labels = inputs, labels
        self.problems = len(self.rows)
        self.samples = labels.count(self.rows)
        self.y = labels.values(self.rows)  # every label, for the best constant and the scale
        self.scale = float(max(np.mean(self.y), 1e-6)) if len(self.y) else 1.0

    @classmethod
    def from_dataset(cls, domain: Domain, data: Dataset, exact_only: bool, augment: bool = False) -> _FieldTask:
        """Every problem of a dataset held in memory."""
        inputs = FieldInputs.compute(domain, data.context, data.goal)
        labels = FieldLabels.from_parts(domain, inputs.field_shape, [data], exact_only=exact_only)
        return cls(domain, inputs, labels, augment=augment)

    def __len__(self) -> int:
        return self.samples

    def _inputs(self, rows: np.ndarray) -> tuple[torch.Tensor, torch.Tensor]:
        """``x, base`` of the dataset's problems ``rows``, float32 (converted by torch, faster than numpy)."""
        return tuple(torch.from_numpy(v[rows]).float() for v in (self.inputs.x, self.inputs.base))

    def arrays(self, idx: np.ndarray) -> tuple[torch.Tensor, ...]:
        """``x, base, target, mask`` of the task's problems ``idx``, as tensors."""
        rows = self.rows[np.asarray(idx, dtype=np.int64)]
        target, mask = self.labels.dense(rows)
        return (*self._inputs(rows), torch.from_numpy(target), torch.from_numpy(mask))

    @staticmethod
    def input_shape(domain: Domain) -> tuple[int, ...]:
        info = domain.field_encoder_info()
        return (len(info["channels"]), int(info["values_per_cell"]))

    def target_metadata(self, scale: float) -> dict[str, Any]:
        return {"transform": "none", "scale": 1.0, "label_scale": scale}

    def draw(self, rng: np.random.Generator, batch_size: int) -> tuple[np.ndarray, int]:
        """The batch's problems and its symmetry element (``0``, the identity, without augmentation).

        The element is drawn after the problems, so a run with augmentation sees the same problems
        as one without."""
        idx = rng.integers(0, self.problems, batch_size)
        group = len(D4) if self.domain.specs.field_symmetry == "d4" else 2
        return idx, (int(rng.integers(0, group)) if self.augment else 0)

    def loss(self, model, batch, scale, a, dev, memory_format) -> torch.Tensor:
        """The loss at the batch's labels. With a symmetry element the inputs are turned and the
        prediction turned back, then read at the labels' own positions: the same (prediction,
        label) pairs as turning the labels, without making dense targets."""
        idx, element = batch
        rows = self.rows[np.asarray(idx, dtype=np.int64)]
        x, base = self._inputs(rows)
        mirror = element and self.domain.specs.field_symmetry == "mirror"
        if mirror:
            x, base = self.domain.mirror_fields(x, "input"), self.domain.mirror_fields(base, "field")
        elif element:
            turn = self.domain.turn_fields
            x, base = turn(x, element, "input"), turn(base, element, "field")
        pred = model(x.to(dev, memory_format=memory_format), base.to(dev)).float()  # float32 under autocast
        if mirror:
            pred = self.domain.mirror_fields(pred, "field")  # its own inverse
        elif element:
            pred = self.domain.turn_fields(pred, element, "field", inverse=True)
        which, pos, y = (torch.from_numpy(v).to(dev) for v in self.labels.gather(rows))
        got = pred.reshape(len(rows), -1)[which, pos]
        return asymmetric_loss(got / scale, y / scale, a)

    def test_set(self, seed: int, limit: int):
        """A fixed subset of at most ``limit`` of the task's problems (all of them if fewer), and
        their labels."""
        pick = np.arange(self.problems)
        if self.problems > limit:
            pick = np.sort(np.random.default_rng([seed, 104729]).permutation(self.problems)[:limit])
        return pick, torch.from_numpy(self.labels.values(self.rows[pick]).astype(np.float32))

    def predict(self, model, test, scale, dev, memory_format) -> tuple[torch.Tensor, torch.Tensor]:
        pick = test[0]
        preds, ys = [], []
        for i in range(0, len(pick), 64):
            x, base, target, mask = self.arrays(pick[i : i + 64])
            pred = model(x.to(dev, memory_format=memory_format), base.to(dev)).float().cpu()
            preds.append(pred[mask])
            ys.append(target[mask])
        return torch.cat(preds), torch.cat(ys)


class _FieldMix:
    """Map-shaped training on several datasets at once (several map sizes or families), each part a
    :class:`_FieldTask` of its own domain.

    A step draws one part, then a batch of that part's problems alone (one map size a batch). A part
    of ``c`` cells a map draws ``batch_size * c0 / c`` maps (``c0``: the first part's cells; at least
    one), so every step holds about as many cells, and a part is drawn with probability proportional
    to its problems over its batch size, so every problem is drawn about equally often, as in one
    dataset."""

    kind = "field"

    def __init__(self, parts: list[_FieldTask]):
        self.parts = parts
        self.problems = sum(t.problems for t in parts)
        self.samples = sum(t.samples for t in parts)
        self.y = np.concatenate([t.y for t in parts])
        self.scale = float(max(np.mean(self.y), 1e-6)) if len(self.y) else 1.0
        self.cells = [int(np.prod(t.inputs.x.shape[-2:])) for t in parts]

    def __len__(self) -> int:
        return self.samples

    def batch_sizes(self, batch_size: int) -> list[int]:
        """Maps a batch of each part: as many cells as ``batch_size`` maps of the first part's size."""
        return [max(1, round(batch_size * self.cells[0] / c)) for c in self.cells]

    def target_metadata(self, scale: float) -> dict[str, Any]:
        return self.parts[0].target_metadata(scale)

    def draw(self, rng: np.random.Generator, batch_size: int):
        sizes = self.batch_sizes(batch_size)
        weight = np.array([t.problems / b for t, b in zip(self.parts, sizes)], dtype=np.float64)
        i = int(rng.choice(len(self.parts), p=weight / weight.sum()))
        return i, self.parts[i].draw(rng, sizes[i])

    def loss(self, model, batch, scale, a, dev, memory_format) -> torch.Tensor:
        """The drawn part's loss with its errors in that part's own scale (its mean label), not the
        run's: a dataset of long paths, whose errors are long too, does not drown one of short
        paths. (The run's training loss of a mixture is therefore not in cost units.)"""
        i, inner = batch
        return self.parts[i].loss(model, inner, self.parts[i].scale, a, dev, memory_format)

    def test_set(self, seed: int, limit: int):
        """Each part's fixed subset, ``limit`` shared in proportion to the parts' problems, and every
        label of them in the order :meth:`predict` gives them."""
        tests = [t.test_set(seed, max(1, round(limit * t.problems / self.problems))) for t in self.parts]
        return tests, torch.cat([y for _, y in tests])

    def predict(self, model, test, scale, dev, memory_format) -> tuple[torch.Tensor, torch.Tensor]:
        out = [t.predict(model, part, scale, dev, memory_format) for t, part in zip(self.parts, test[0])]
        return torch.cat([p for p, _ in out]), torch.cat([y for _, y in out])


def _mix_domains(paths: list, domain_params: dict | None) -> list[Domain]:
    """The domain of each dataset of a mixture: one domain id and one field encoder (what a checkpoint
    must share with a domain to serve it), the map size, density and family free."""
    domains = []
    for path in paths:
        m = load_manifest(path)["domain"]
        domains.append(make(m["id"], **{**m["params"], **(domain_params or {})}))
    first = base_metadata(domains[0], kind="field")
    for path, d in zip(paths[1:], domains[1:]):
        try:
            diffs = setting_diffs(first, d, where=str(path))
        except CheckpointError as exc:
            raise ValueError(f"{path} cannot train with {paths[0]} in one run: {exc}") from None
        if diffs:
            what = "; ".join(diffs)
            raise ValueError(f"{path} cannot train with {paths[0]} in one run: {what} ({paths[0]} vs {path})")
    return domains


def _split_rows(num_problems: int, fraction: float, seed: int) -> tuple[np.ndarray, np.ndarray | None]:
    """Training and held-out problem rows (sorted): a split by scenario, never by sample."""
    if fraction == 0:
        return np.arange(num_problems), None
    order = np.random.default_rng([seed, 7919]).permutation(num_problems)
    n_test = max(1, math.ceil(fraction * num_problems))
    if n_test >= num_problems:
        raise ValueError(f"test_fraction {fraction} leaves no training scenario out of {num_problems}")
    return np.sort(order[n_test:]), np.sort(order[:n_test])


def _split(data: Dataset, fraction: float, seed: int) -> tuple[Dataset, Dataset | None]:
    train_rows, test_rows = _split_rows(data.num_problems, fraction, seed)
    if test_rows is None:
        return data, None
    return data.select_problems(train_rows), data.select_problems(test_rows)


def _dataset_ident(data: Dataset) -> dict[str, Any]:
    m = data.manifest
    return {
        "path": str(data.path),
        "dataset_id": m.get("dataset_id"),
        "explorer": m["explorer"],
        "scenarios": m["scenarios"],
        "seed": m["seed"],
        "samples": m["samples"],
    }


def _where_free(ident: dict[str, Any] | list | None) -> dict[str, Any] | list | None:
    """A dataset's identity (or a mixture's list of them) without its path: a moved dataset is the
    same dataset."""
    if isinstance(ident, list):
        return [_where_free(i) for i in ident]
    return None if ident is None else {k: v for k, v in ident.items() if k != "path"}


def train(
    data: str | os.PathLike | Sequence[str | os.PathLike],
    out: str | os.PathLike,
    config: TrainConfig | None = None,
    *,
    data_test: str | os.PathLike | None = None,
    device: str = "cpu",
    threads: int | None = None,
    progress: bool = True,
    _on_step=None,
) -> dict[str, Any]:
    """Train ``config.model`` on the dataset folder ``data`` and write the run folder ``out``.

    The split into training and test data is by scenario, never by sample: with ``data_test`` the
    whole of ``data`` trains and ``data_test`` tests; otherwise ``config.test_fraction`` of the
    scenarios of ``data`` is held out.

    ``data`` may list several dataset folders (map-shaped models only): one domain and one field
    encoder, with map sizes, densities and families free (several scales and families in one run,
    see :class:`_FieldMix` for how batches are drawn). Each is split alike; the first one's domain is
    the run's (its calibration problems are drawn from it). A run folder that already holds a checkpoint of the same
    configuration resumes from it; one of another configuration is refused.

    Returns the run summary (also written to ``out/summary.json``).
    """
    config = config or TrainConfig()
    config.validate()
    dev = resolve_device(device)
    if config.precision == "bf16" and dev.type not in ("cpu", "cuda"):
        raise ValueError(f"precision='bf16' runs on a CPU or a CUDA GPU, not on device {dev.type!r}")
    torch.set_num_threads(threads or os.cpu_count() or 1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    paths = [data] if isinstance(data, (str, os.PathLike)) else list(data)
    if not paths:
        raise ValueError("train needs at least one dataset folder")
    data = paths[0]
    manifest = load_manifest(data)
    domain = make(manifest["domain"]["id"], **{**manifest["domain"]["params"], **(config.domain_params or {})})
    if len(paths) > 1 and data_test is not None:
        raise ValueError("data_test serves one training dataset; several are split alike instead")
    if data_test is not None and load_manifest(data_test)["domain"] != manifest["domain"]:
        raise ValueError(f"{data_test} holds data of another domain than {data}")
    init_ckpt = None
    if config.init is not None:  # fine-tuning: the init's model unless one is named
        init_ckpt = load_checkpoint(config.init, map_location="cpu")
        if config.model is None:
            config = dataclasses.replace(config, model=init_ckpt["metadata"]["model"]["name"])
    config = config.resolved(domain)
    config.validate()
    if config.model not in MODEL_KINDS:
        raise ValueError(f"unknown model {config.model!r}; choose one of {', '.join(MODEL_KINDS)}")
    kind = MODEL_KINDS[config.model]
    task_cls = _FieldTask if kind == "field" else _StateTask
    try:
        input_shape = task_cls.input_shape(domain)
    except NotImplementedError:
        what = "a field encoder (map-shaped models)" if kind == "field" else "an encoder"
        raise ValueError(f"{config.model} needs {what}, and domain {domain.id!r} has none") from None
    if config.augment:
        if kind != "field":
            raise ValueError(f"augment applies to map-shaped models; {config.model} is a per-state model")
        if domain.specs.field_symmetry is None:
            raise ValueError(
                f"augment needs a domain that claims a field symmetry (specs.field_symmetry 'd4' or "
                f"'mirror'); {domain.id} claims none"
            )
    if len(paths) > 1 and kind != "field":
        raise ValueError(f"several datasets train map-shaped models only; {config.model} is a per-state model")
    idents = None
    if len(paths) > 1:
        trs, tes, idents = [], [], []
        for path, dom in zip(paths, _mix_domains(paths, config.domain_params)):
            part, p_inputs, p_labels = load_field_data(path, dom, exact_only=config.exact_only)
            train_rows, test_rows = _split_rows(part.num_problems, config.test_fraction, config.seed)
            trs.append(_FieldTask(dom, p_inputs, p_labels, train_rows, augment=config.augment))
            if test_rows is not None:
                tes.append(_FieldTask(dom, p_inputs, p_labels, test_rows))
            idents.append(_dataset_ident(part))
        full, test_data = None, None
        tr, te = _FieldMix(trs), (_FieldMix(tes) if tes else None)
    elif kind == "field":
        # problems, inputs and compact labels, read shard by shard (never every sample row at once)
        full, inputs, labels = load_field_data(data, domain, exact_only=config.exact_only)
        if data_test is not None:
            test_data, t_inputs, t_labels = load_field_data(data_test, domain, exact_only=config.exact_only)
            tr = _FieldTask(domain, inputs, labels, augment=config.augment)
            te = _FieldTask(domain, t_inputs, t_labels)
        else:
            test_data = None
            train_rows, test_rows = _split_rows(full.num_problems, config.test_fraction, config.seed)
            tr = _FieldTask(domain, inputs, labels, train_rows, augment=config.augment)
            te = _FieldTask(domain, inputs, labels, test_rows) if test_rows is not None else None
    else:
        full = load_dataset(data)
        if data_test is not None:
            train_data, test_data = full, load_dataset(data_test)
        else:
            train_data, test_data = _split(full, config.test_fraction, config.seed)
        tr = _StateTask(domain, train_data, config.exact_only)
        te = _StateTask(domain, test_data, config.exact_only) if test_data is not None else None
    if len(tr) == 0:
        raise ValueError(f"{data}: no training samples")

    scale = tr.scale  # targets are learned as cost / scale
    model_params = {**config.model_params}
    if kind == "field":
        model_params.update(param=config.param, scale=scale)
    metadata = {
        **base_metadata(domain, kind=kind),
        "input_shape": list(input_shape),
        "model": {"name": config.model, "kind": kind, "params": model_params},
        "target": tr.target_metadata(scale),
        "training": dataclasses.asdict(config),
        "dataset": idents if idents is not None else _dataset_ident(full),
        "dataset_test": _dataset_ident(test_data) if data_test is not None else None,
        "split": {
            "train_problems": int(tr.problems),
            "test_problems": int(te.problems) if te is not None else 0,
        },
    }

    ckpt_path = out / "checkpoint.pt"
    ckpt = load_checkpoint(ckpt_path) if ckpt_path.exists() else None
    init_state = None
    if config.init is not None:
        init_meta, init_state = _init_weights(init_ckpt, config.model, domain, kind)
        model_params = saved_model_params(init_meta)  # the init's architecture, scale included
        metadata["model"]["params"] = model_params
        metadata["init"] = {"from": config.init, "model_sha256": init_meta["_sha256"]}
    if ckpt is not None and ckpt["metadata"]["model"]["name"] == config.model:
        # A run resumes with the architecture it began with, even where a default changed since.
        model_params = saved_model_params(ckpt["metadata"])
        metadata["model"]["params"] = model_params
    torch.manual_seed(config.seed)
    try:
        model = build_model(config.model, input_shape, **model_params)
    except TypeError as exc:
        raise ValueError(f"{config.model} does not take model_params {config.model_params}: {exc}") from None
    if hasattr(model, "norm"):
        # recorded explicitly, so that the checkpoint does not depend on the constructor's default
        model_params["norm"] = model.norm
    if init_state is not None and ckpt is None:
        model.load_state_dict(init_state)
    # ~1.8x faster convolutions on CPU for the paper's CNN (measured); map-shaped inputs are images too
    channels_last = dev.type == "cpu" and (len(input_shape) == 3 or kind == "field")
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(dev, memory_format=memory_format)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    rows: list[dict[str, Any]] = []
    start_step = 0
    elapsed_before = 0.0

    if ckpt is not None:
        old = ckpt["metadata"]
        # Options added after a run began take their defaults: such a run resumes unchanged.
        old_training = {**dataclasses.asdict(_OLD_DEFAULTS), **old["training"]}
        if (
            old_training != metadata["training"]
            or _where_free(old["dataset"]) != _where_free(metadata["dataset"])
            or _where_free(old["dataset_test"]) != _where_free(metadata["dataset_test"])
        ):
            raise CheckpointError(
                f"{out} holds a training run of another configuration or dataset; use another --out"
            )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        start_step = int(ckpt["step"])
        rows = list(ckpt["curves"])
        elapsed_before = float(ckpt["seconds"])

    # A fixed subset of held-out samples, encoded once (map-shaped models: every held-out problem).
    const = best_constant(tr.y, config.loss_a)
    const_test_loss = None
    test = None
    if te is not None and len(te):
        test = te.test_set(config.seed, config.eval_problems if kind == "field" else config.eval_samples)
        y_all = test[1]
        const_test_loss = float(asymmetric_loss(torch.full_like(y_all, const), y_all, config.loss_a))

    def evaluate_test() -> dict[str, float]:
        if te is None or not len(te):
            return {}
        model.eval()
        with torch.no_grad():
            pred, y_test = te.predict(model, test, scale, dev, memory_format)
        model.train()
        if not torch.isfinite(pred).all():
            raise FloatingPointError("the model produced NaN or infinite values on the test set; lower --lr")
        return {
            "test_loss": float(asymmetric_loss(pred, y_test, config.loss_a)),
            "test_mae": float((pred - y_test).abs().mean()),
            "test_overestimate_rate": float((pred > y_test + 0.5).float().mean()),
        }

    def save(step: int, seconds: float) -> None:
        save_checkpoint(
            ckpt_path,
            metadata,
            {
                "model": model.state_dict(),
                "optimizer": opt.state_dict(),
                "step": step,
                "curves": rows,
                "seconds": seconds,
            },
        )

    def write_curves() -> None:
        buf = io.StringIO()
        fields = ["step", "train_loss", "test_loss", "test_mae", "test_overestimate_rate", "seconds"]
        w = csv.DictWriter(buf, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
        with atomic_write(out / "curves.csv", "w") as fh:
            fh.write(buf.getvalue())

    t0 = time.perf_counter()
    running, count = 0.0, 0
    step = start_step
    with Progress(config.steps, f"train {config.model}", enabled=progress, unit=" steps") as bar:
        bar.resume(start_step)
        try:
            while step < config.steps:
                batch = tr.draw(np.random.default_rng([config.seed, step]), config.batch_size)
                if config.lr_schedule == "cosine":
                    for group in opt.param_groups:
                        group["lr"] = config.lr * 0.5 * (1.0 + math.cos(math.pi * step / config.steps))
                opt.zero_grad(set_to_none=True)
                with torch.autocast(dev.type, dtype=torch.bfloat16, enabled=config.precision == "bf16"):
                    loss = tr.loss(model, batch, scale, config.loss_a, dev, memory_format)
                if not torch.isfinite(loss):
                    raise FloatingPointError(f"training loss became {loss.item()} at step {step}; lower --lr")
                loss.backward()
                opt.step()
                step += 1
                running += float(loss.detach()) * scale * scale  # in cost units, like the test loss
                count += 1
                if _on_step is not None:
                    _on_step(step)
                if step % config.eval_every == 0 or step == config.steps:
                    row = {
                        "step": step,
                        "train_loss": running / count,
                        **evaluate_test(),
                        "seconds": round(elapsed_before + time.perf_counter() - t0, 3),
                    }
                    rows.append(row)
                    running, count = 0.0, 0
                    write_curves()
                    bar.update(
                        0,
                        postfix=f"train {row['train_loss']:.3g} test {row.get('test_loss', float('nan')):.3g}",
                    )
                if step % config.checkpoint_every == 0:
                    save(step, elapsed_before + time.perf_counter() - t0)
                bar.update(1)
        except KeyboardInterrupt:
            # Steps since the last evaluation are lost from the curve average only, not from the weights.
            save(step, elapsed_before + time.perf_counter() - t0)
            raise

    seconds = elapsed_before + time.perf_counter() - t0
    if step > start_step or not (out / "model.pt").is_file():
        # a finished run asked again writes nothing: its files (and the calibration bound to
        # model.pt's bytes) stay as they are
        save(step, seconds)
        final_meta = {**metadata, "steps_done": step, "train_seconds": round(seconds, 2)}
        save_checkpoint(out / "model.pt", final_meta, {"model": model.state_dict()})
    summary = {
        "model": config.model,
        "steps": step,
        "train_seconds": round(seconds, 2),
        "train_samples": len(tr),
        "test_samples": len(te) if te is not None else 0,
        "train_problems": metadata["split"]["train_problems"],
        "test_problems": metadata["split"]["test_problems"],
        "final": rows[-1] if rows else {},
        "constant_baseline": {"value": const, "test_loss": const_test_loss},
        "config": dataclasses.asdict(config),
        "dataset": metadata["dataset"],
    }
    if config.calibrate:
        done = _recorded_calibration(out) if step == start_step else None
        summary["calibration"] = done or _calibrate_run(domain, out, config, device=device, progress=progress)
    write_json_atomic(out / "summary.json", summary)
    return summary


#: What a run recorded before an option existed reads as (so such a run resumes unchanged).
_OLD_DEFAULTS = TrainConfig(
    model="paper-cnn",
    steps=4096,
    batch_size=1024,
    lr_schedule="constant",
    model_params={},
    augment=False,
    calibrate=False,
    symmetrize=False,
)


def _recorded_calibration(out: Path) -> dict | None:
    """The calibration a finished run already recorded (still valid for its model.pt), else None."""
    from learnheur.heuristics.calibration import CalibrationError, load_calibration

    record = out / HEURISTIC_FILE
    if not record.is_file():
        return None
    try:
        made = read_json(record)
        sym = bool(made.get("symmetrize", False))
        cal = load_calibration(out, symmetrize=sym, clip=made.get("clip", "h_adm"))
    except (CalibrationError, ValueError, OSError):
        return None
    return {k: cal.get(k) for k in _SUMMARY_KEYS}


_SUMMARY_KEYS = ("factor", "met", "eps", "target_cost", "scenarios", "seed", "clip")


def _clips(domain: Domain, config: TrainConfig) -> tuple[str, ...]:
    """The clips training calibrates: ``config.clip``, or both where the field's base is not h_adm."""
    if config.clip is not None:
        return (config.clip,)
    base = domain.field_encoder_info().get("base", "h_adm") if _has_field_encoder(domain) else "h_adm"
    kind = MODEL_KINDS.get(config.model, "state")
    return ("h_adm", "base") if kind == "field" and base not in (None, "h_adm") else ("h_adm",)


def _calibrate_run(domain: Domain, out: Path, config: TrainConfig, *, device: str, progress: bool) -> dict:
    """Choose the run's inflation (and, see :attr:`TrainConfig.clip`, its clip) on validation
    scenarios, save each calibration, and record how to use the run."""
    from learnheur.experiments.calibrate import calibrate_inflation, save_calibration

    records = []
    for clip in _clips(domain, config):
        record = calibrate_inflation(
            domain,
            out,
            eps=config.calibration_eps,
            scenarios=config.calibration_scenarios,
            seed=config.calibration_seed,
            confidence=config.calibration_confidence,
            predict=config.calibration_predict,
            bound_method=config.calibration_bound,
            symmetrize=bool(config.symmetrize),
            clip=clip,
            device=device,
            progress=progress,
        )
        save_calibration(out, record)
        records.append(record)
    # a clip that meets the cost target over one that does not; then the fewest expansions (the
    # chosen row of each table); ties go to h_adm, the first
    best = min(records, key=lambda r: (not r["met"], _chosen_row(r)["expanded_total"]))
    write_json_atomic(
        out / HEURISTIC_FILE,
        {
            "inflation": "calibrated",
            "symmetrize": bool(config.symmetrize),
            "factor": best["factor"],
            "clip": best["clip"],
        },
    )
    return {k: best[k] for k in _SUMMARY_KEYS}


def _chosen_row(record: dict) -> dict:
    return next(row for row in record["table"] if row["factor"] == record["factor"])


def _init_weights(ckpt: dict[str, Any], model: str, domain: Domain, kind: str):
    """``(metadata, weights)`` of the loaded checkpoint fine-tuning starts from, checked against this run."""
    from learnheur._io import file_sha256

    meta = ckpt["metadata"]
    where = ckpt["path"]
    if meta["model"]["name"] != model:
        raise CheckpointError(
            f"{where} holds a {meta['model']['name']}, not a {model}: fine-tuning keeps the model"
        )
    if meta["domain"]["id"] != domain.id:
        raise CheckpointError(f"{where} was trained on {meta['domain']['id']!r}, not on {domain.id!r}")
    enc = domain.field_encoder_info() if kind == "field" else domain.encoder_info()
    saved = meta["encoder"]
    for key in ("name", "version", "channels"):
        if saved.get(key) != enc.get(key):
            raise CheckpointError(
                f"{where}: encoder {key} {saved.get(key)!r} vs this domain's {enc.get(key)!r}"
            )
    if kind != "field" and saved.get("shape") != enc.get("shape"):
        raise CheckpointError(
            f"{where}: input shape {saved.get('shape')} vs this domain's {enc.get('shape')}"
        )
    meta = {**meta, "_sha256": file_sha256(ckpt["path"])}
    return meta, ckpt["model"]


def saved_model_params(metadata: dict[str, Any]) -> dict[str, Any]:
    """The constructor arguments a checkpoint's model was built with.

    Field models saved before their ``norm`` option existed had no normalisation: they get
    ``norm="none"``, whatever the constructor's default is now, so old checkpoints load unchanged."""
    params = dict(metadata["model"]["params"])
    if metadata["model"]["name"] in ("field-cnn", "field-unet"):
        params.setdefault("norm", "none")
    return params


def load_model(path: str | os.PathLike, *, domain: Domain | None = None, device: str = "cpu"):
    """A trained model ready for inference, with its checkpoint metadata: ``(model, metadata)``."""
    ckpt = load_checkpoint(path, domain=domain, map_location="cpu")
    meta = ckpt["metadata"]
    where = ckpt["path"]
    try:
        model = build_model(meta["model"]["name"], tuple(meta["input_shape"]), **saved_model_params(meta))
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{where}: its model description does not build a model ({exc})") from None
    if not isinstance(ckpt.get("model"), dict):
        raise CheckpointError(f"{where}: the checkpoint holds no model weights")
    try:
        model.load_state_dict(ckpt["model"])
    except RuntimeError as exc:
        first = str(exc).strip().splitlines()
        detail = "; ".join(line.strip() for line in first[1:4]) or first[0]
        raise CheckpointError(f"{where}: its weights do not fit the model it describes ({detail})") from None
    model.eval()
    return model.to(resolve_device(device)), meta
