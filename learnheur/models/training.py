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
from pathlib import Path
from typing import Any

import numpy as np
import torch

from learnheur._io import atomic_write, write_json_atomic
from learnheur._progress import Progress
from learnheur.data.dataset import Dataset, load_dataset
from learnheur.domain import Domain
from learnheur.models.checkpoint import CheckpointError, base_metadata, load_checkpoint, save_checkpoint
from learnheur.models.losses import asymmetric_loss
from learnheur.models.zoo import build_model
from learnheur.registry import make

__all__ = ["TrainConfig", "best_constant", "load_model", "resolve_device", "train"]


@dataclasses.dataclass
class TrainConfig:
    """Training configuration; the defaults are the paper's (Adam, 4096 steps of 1024, lr 1e-3, a = -2.5)."""

    model: str = "paper-cnn"
    steps: int = 4096
    batch_size: int = 1024
    lr: float = 1e-3
    loss_a: float = -2.5
    seed: int = 0
    #: Share of the training dataset's *scenarios* held out for the test loss when no test set is given.
    test_fraction: float = 0.1
    eval_every: int = 64
    #: Test loss is computed on at most this many held-out samples (a fixed subset).
    eval_samples: int = 8192
    checkpoint_every: int = 256
    #: Drop upper-bound (OPEN) labels and train on exact ones only.
    exact_only: bool = False

    def validate(self) -> None:
        for name in ("steps", "batch_size", "eval_every", "eval_samples", "checkpoint_every"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)}")
        if not self.lr > 0:
            raise ValueError(f"lr must be > 0, got {self.lr}")
        if not 0 <= self.test_fraction < 1:
            raise ValueError(f"test_fraction must be in [0, 1), got {self.test_fraction}")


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


class _Encoded:
    """Turns sample rows of a dataset into network inputs, through the domain's encoder."""

    def __init__(self, domain: Domain, data: Dataset, exact_only: bool):
        self.domain = domain
        self.data = data
        rows = np.flatnonzero(data.exact) if exact_only else np.arange(len(data))
        self.rows = rows
        self.y = data.cost_to_go[rows].astype(np.float32)

    def __len__(self) -> int:
        return len(self.rows)

    def inputs(self, idx: np.ndarray) -> np.ndarray:
        r = self.rows[idx]
        sp = self.data.sample_problem[r]
        ctx = {k: v[sp] for k, v in self.data.context.items()}
        return self.domain.encode_arrays(ctx, self.data.goal[sp], self.data.state[r])


def _split(data: Dataset, fraction: float, seed: int) -> tuple[Dataset, Dataset | None]:
    if fraction == 0:
        return data, None
    order = np.random.default_rng([seed, 7919]).permutation(data.num_problems)
    n_test = max(1, math.ceil(fraction * data.num_problems))
    if n_test >= data.num_problems:
        raise ValueError(f"test_fraction {fraction} leaves no training scenario out of {data.num_problems}")
    return data.select_problems(np.sort(order[n_test:])), data.select_problems(np.sort(order[:n_test]))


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


def train(
    data: str | os.PathLike,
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
    scenarios of ``data`` is held out. A run folder that already holds a checkpoint of the same
    configuration resumes from it; one of another configuration is refused.

    Returns the run summary (also written to ``out/summary.json``).
    """
    config = config or TrainConfig()
    config.validate()
    dev = resolve_device(device)
    torch.set_num_threads(threads or os.cpu_count() or 1)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)

    full = load_dataset(data)
    domain = make(full.manifest["domain"]["id"], **full.manifest["domain"]["params"])
    if data_test is not None:
        train_data, test_data = full, load_dataset(data_test)
        if test_data.manifest["domain"] != full.manifest["domain"]:
            raise ValueError(f"{data_test} holds data of another domain than {data}")
    else:
        train_data, test_data = _split(full, config.test_fraction, config.seed)
    tr = _Encoded(domain, train_data, config.exact_only)
    te = _Encoded(domain, test_data, config.exact_only) if test_data is not None else None
    if len(tr) == 0:
        raise ValueError(f"{data}: no training samples")
    input_shape = tuple(domain.encoder_info()["shape"])

    scale = float(max(np.mean(tr.y), 1e-6))  # targets are learned as cost / scale
    metadata = {
        **base_metadata(domain),
        "input_shape": list(input_shape),
        "model": {"name": config.model, "params": {}},
        "target": {"transform": "divide", "scale": scale},
        "training": dataclasses.asdict(config),
        "dataset": _dataset_ident(full),
        "dataset_test": _dataset_ident(test_data) if data_test is not None else None,
        "split": {
            "train_problems": int(train_data.num_problems),
            "test_problems": int(test_data.num_problems) if test_data is not None else 0,
        },
    }

    torch.manual_seed(config.seed)
    model = build_model(config.model, input_shape)
    channels_last = dev.type == "cpu" and len(input_shape) == 3  # ~1.8x faster convolutions on CPU
    memory_format = torch.channels_last if channels_last else torch.contiguous_format
    model = model.to(dev, memory_format=memory_format)
    opt = torch.optim.Adam(model.parameters(), lr=config.lr)
    rows: list[dict[str, Any]] = []
    start_step = 0
    elapsed_before = 0.0

    ckpt_path = out / "checkpoint.pt"
    if ckpt_path.exists():
        ckpt = load_checkpoint(ckpt_path)
        old = ckpt["metadata"]
        if (
            old["training"] != metadata["training"]
            or old["dataset"] != metadata["dataset"]
            or old["dataset_test"] != metadata["dataset_test"]
        ):
            raise CheckpointError(
                f"{out} holds a training run of another configuration or dataset; use another --out"
            )
        model.load_state_dict(ckpt["model"])
        opt.load_state_dict(ckpt["optimizer"])
        start_step = int(ckpt["step"])
        rows = list(ckpt["curves"])
        elapsed_before = float(ckpt["seconds"])

    # A fixed subset of held-out samples, encoded once.
    if te is not None and len(te):
        pick = np.random.default_rng([config.seed, 104729]).permutation(len(te))[: config.eval_samples]
        x_test = torch.from_numpy(te.inputs(np.sort(pick)))
        y_test = torch.from_numpy(te.y[np.sort(pick)])
        const = best_constant(tr.y, config.loss_a)
        const_test_loss = float(asymmetric_loss(torch.full_like(y_test, const), y_test, config.loss_a))
    else:
        x_test = y_test = None
        const, const_test_loss = best_constant(tr.y, config.loss_a), None

    def evaluate_test() -> dict[str, float]:
        if x_test is None:
            return {}
        model.eval()
        preds = []
        with torch.no_grad():
            for i in range(0, len(x_test), 2048):
                xb = x_test[i : i + 2048].to(dev, memory_format=memory_format)
                preds.append(model(xb).float().cpu() * scale)
        model.train()
        pred = torch.cat(preds)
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
        bar.update(start_step)
        try:
            while step < config.steps:
                idx = np.random.default_rng([config.seed, step]).integers(0, len(tr), config.batch_size)
                xb = torch.from_numpy(tr.inputs(idx)).to(dev, memory_format=memory_format)
                yb = torch.from_numpy(tr.y[idx] / scale).to(dev)
                opt.zero_grad(set_to_none=True)
                loss = asymmetric_loss(model(xb), yb, config.loss_a)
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
    write_json_atomic(out / "summary.json", summary)
    return summary


def load_model(path: str | os.PathLike, *, domain: Domain | None = None, device: str = "cpu"):
    """A trained model ready for inference, with its checkpoint metadata: ``(model, metadata)``."""
    ckpt = load_checkpoint(path, domain=domain, map_location="cpu")
    meta = ckpt["metadata"]
    model = build_model(meta["model"]["name"], tuple(meta["input_shape"]), **meta["model"]["params"])
    model.load_state_dict(ckpt["model"])
    model.eval()
    return model.to(resolve_device(device)), meta
