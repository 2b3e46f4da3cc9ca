"""Datasets of labelled states on disk: shards of ``.npz`` arrays plus a JSON manifest.

On-disk format (version 1), readable with numpy alone::

    DIR/manifest.json          what was generated, how, and which shards are complete
    DIR/shard-00000.npz        scenarios [0, shard_size)
    DIR/shard-00001.npz        scenarios [shard_size, 2 * shard_size)
    ...

Each shard holds, for its ``P`` problems (scenarios) and ``N`` samples:

==================  ==============  =========================================================
array               shape           meaning
==================  ==============  =========================================================
``problem_index``   (P,) int64      global scenario number (its seed is ``[seed, index]``)
``start``           (P, D)          start state of each problem, as ``Domain.states_to_array``
``goal``            (P, D)          goal state of each problem
``context.NAME``    (P, ...)        each context array of the problems, stored once per problem
``sample_problem``  (N,) int32      row of the sample's problem in this shard's arrays
``state``           (N, D)          the sample's state
``cost_to_go``      (N,) float64    its cost to the problem's goal
``exact``           (N,) bool       ``True``: optimal cost; ``False``: an upper bound (OPEN node)
==================  ==============  =========================================================

For example, all samples of a grid-world dataset with their maps::

    import json, numpy as np
    m = json.load(open("DIR/manifest.json"))
    for shard in m["shards"]:
        z = np.load("DIR/" + shard["file"])
        maps = z["context.occupancy"][z["sample_problem"]]   # (N, H, W), True = blocked
        rows, cols = z["state"].T
        y = z["cost_to_go"]

Every file is written atomically (temporary file, then rename), so a shard listed in the manifest
is always complete.
"""

from __future__ import annotations

import dataclasses
import hashlib
import io
import os
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learnheur._io import atomic_write, file_sha256, read_json
from learnheur.domain import Domain, Problem
from learnheur.explore.explorers import Exploration

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "Dataset",
    "DatasetError",
    "concat_shards",
    "dataset_summary",
    "iter_shards",
    "load_dataset",
    "pack_shard",
    "write_shard",
]

FORMAT = "learnheur-dataset"
FORMAT_VERSION = 1
#: A shard's 0-d string array naming the configuration that made it (a digest of the manifest's
#: domain, explorer, scenarios, seed and shard size); read only when adopting a shard on resume.
ORIGIN = "origin"
#: Arrays every shard holds (besides ``context:*``); a shard lacking one is refused, naming it.
REQUIRED = ("problem_index", "start", "goal", "sample_problem", "state", "cost_to_go", "exact")
_CTX = "context."


class DatasetError(ValueError):
    """A dataset folder that is missing, incomplete, corrupt or of another configuration."""


def pack_shard(
    domain: Domain, problem_indices: Sequence[int], explorations: Sequence[Exploration]
) -> dict[str, np.ndarray]:
    """Arrays of one shard (see the module docstring) from one exploration per problem."""
    problems = [e.problem for e in explorations]
    arrays: dict[str, np.ndarray] = {
        "problem_index": np.asarray(problem_indices, dtype=np.int64),
        "start": domain.states_to_array([p.start for p in problems]),
        "goal": domain.states_to_array([p.goal for p in problems]),
    }
    names = sorted(problems[0].context) if problems else []
    for name in names:
        try:
            arrays[_CTX + name] = np.stack([np.asarray(p.context[name]) for p in problems])
        except ValueError as exc:
            raise DatasetError(
                f"context {name!r} differs in shape between problems of one shard: {exc}"
            ) from exc
    counts = [len(e) for e in explorations]
    arrays["sample_problem"] = np.repeat(np.arange(len(problems), dtype=np.int32), counts)
    all_states = [s for e in explorations for s in e.states]
    arrays["state"] = (
        domain.states_to_array(all_states) if all_states else np.zeros((0, domain.specs.state_dim))
    )
    arrays["cost_to_go"] = np.concatenate([e.cost_to_go for e in explorations]) if problems else np.zeros(0)
    arrays["exact"] = np.concatenate([e.exact for e in explorations]) if problems else np.zeros(0, bool)
    return arrays


def write_shard(path: str | os.PathLike, arrays: dict[str, np.ndarray]) -> str:
    """Write a shard atomically; returns its sha256."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    data = buf.getvalue()
    with atomic_write(path, "wb") as fh:
        fh.write(data)
    return hashlib.sha256(data).hexdigest()  # the bytes just written: no need to read them back


@dataclasses.dataclass
class Dataset:
    """A whole dataset in memory: every shard's arrays concatenated, problems numbered ``0..P-1``.

    ``sample_problem`` indexes the problem arrays (``start``, ``goal``, ``context``); ``problem_index``
    gives each problem's global scenario number.
    """

    path: Path
    manifest: dict[str, Any]
    problem_index: np.ndarray
    start: np.ndarray
    goal: np.ndarray
    context: dict[str, np.ndarray]
    sample_problem: np.ndarray
    state: np.ndarray
    cost_to_go: np.ndarray
    exact: np.ndarray

    def __len__(self) -> int:
        return len(self.cost_to_go)

    @property
    def num_problems(self) -> int:
        return len(self.problem_index)

    def problem(self, i: int, domain: Domain) -> Problem:
        """Problem ``i`` rebuilt as a :class:`~learnheur.domain.Problem` of ``domain``."""
        start, goal = domain.array_to_states(np.stack([self.start[i], self.goal[i]]))
        return Problem(start, goal, {k: v[i] for k, v in self.context.items()})

    def select_problems(self, rows: np.ndarray) -> Dataset:
        """The sub-dataset of the given problem rows (a split by scenario, never by sample)."""
        rows = np.asarray(rows, dtype=np.int64)
        remap = np.full(self.num_problems, -1, dtype=np.int64)
        remap[rows] = np.arange(len(rows))
        keep = remap[self.sample_problem] >= 0
        return Dataset(
            self.path,
            self.manifest,
            self.problem_index[rows],
            self.start[rows],
            self.goal[rows],
            {k: v[rows] for k, v in self.context.items()},
            remap[self.sample_problem[keep]].astype(np.int32),
            self.state[keep],
            self.cost_to_go[keep],
            self.exact[keep],
        )

    def without_samples(self) -> Dataset:
        """The same problems with empty sample arrays."""
        return dataclasses.replace(self, **_no_samples(self.state.shape[1:], self.state.dtype))

    def summary(self) -> dict[str, Any]:
        """Counts and label statistics (:func:`dataset_summary` gives the same for a folder, reading
        one shard at a time)."""
        return _summarize(self.manifest, [self])


def _no_samples(state_shape: tuple[int, ...], dtype) -> dict[str, np.ndarray]:
    """Empty sample arrays (a dataset's problems alone)."""
    return {
        "sample_problem": np.zeros(0, np.int32),
        "state": np.zeros((0, *state_shape), dtype),
        "cost_to_go": np.zeros(0),
        "exact": np.zeros(0, bool),
    }


def _summarize(manifest: dict[str, Any], parts) -> dict[str, Any]:
    problems = samples = exact = 0
    total, top = 0.0, -np.inf
    for part in parts:
        problems += part.num_problems
        samples += len(part)
        exact += int(np.count_nonzero(part.exact))
        if len(part):
            total += float(np.sum(part.cost_to_go, dtype=np.float64))
            top = max(top, float(np.max(part.cost_to_go)))
    return {
        "domain": manifest["domain"]["id"],
        "explorer": manifest["explorer"]["name"],
        "explorer_params": manifest["explorer"]["params"],
        "problems": problems,
        "samples": samples,
        "exact_samples": exact,
        "samples_per_problem_mean": samples / problems if problems else 0.0,
        "cost_to_go_mean": total / samples if samples else 0.0,
        "cost_to_go_max": top if samples else 0.0,
    }


def dataset_summary(path: str | os.PathLike, *, verify: bool = True) -> dict[str, Any]:
    """:meth:`Dataset.summary` of a dataset folder, read one shard at a time (memory holds one
    shard, whatever the dataset's size)."""
    manifest = load_manifest(path)
    return _summarize(manifest, (shard for _, shard in iter_shards(path, verify=verify)))


def load_manifest(path: str | os.PathLike) -> dict[str, Any]:
    path = Path(path)
    mpath = path / "manifest.json"
    if not mpath.is_file():
        raise DatasetError(f"{path} is not a learnheur dataset: no manifest.json")
    try:
        manifest = read_json(mpath)
    except (OSError, ValueError) as exc:
        raise DatasetError(f"{mpath}: unreadable manifest: {exc}") from exc
    if manifest.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: not a learnheur dataset manifest")
    if manifest.get("format_version") != FORMAT_VERSION:
        raise DatasetError(
            f"{mpath}: format version {manifest.get('format_version')} (this learnheur reads {FORMAT_VERSION})"
        )
    return manifest


#: The arrays of a dataset that hold one row per problem (besides ``context.*``).
PROBLEM_ARRAYS = ("problem_index", "start", "goal")
#: The arrays that hold one row per sample.
SAMPLE_ARRAYS = ("sample_problem", "state", "cost_to_go", "exact")


def iter_shards(
    path: str | os.PathLike, *, allow_incomplete: bool = False, verify: bool = True, samples: bool = True
) -> Iterator[tuple[int, Dataset]]:
    """Each shard of a dataset folder, in order, as ``(first_problem, shard)``.

    ``shard`` is a :class:`Dataset` of that shard alone (problems numbered from 0 within it);
    ``first_problem`` is its first problem's row in :func:`load_dataset`'s numbering. Memory holds
    one shard at a time, so a caller that keeps only what it needs of each (the labels of a
    map-shaped model, :mod:`learnheur.data.fields`) reads datasets larger than memory. Checks as
    :func:`load_dataset`; ``samples=False`` reads the problem arrays only (the sample arrays are
    empty).
    """
    path = Path(path)
    manifest = load_manifest(path)
    if not manifest.get("complete") and not allow_incomplete:
        raise DatasetError(
            f"{path}: generation is unfinished ({len(manifest['shards'])}/{manifest['num_shards']} shards); "
            "run the same generate command again to resume it"
        )
    if not manifest["shards"]:
        raise DatasetError(f"{path}: the dataset has no shards")
    offset = 0
    for entry in sorted(manifest["shards"], key=lambda e: e["index"]):
        fpath = path / entry["file"]
        if not fpath.is_file():
            raise DatasetError(f"{fpath}: shard listed in the manifest is missing")
        if verify and file_sha256(fpath) != entry["sha256"]:
            raise DatasetError(f"{fpath}: checksum differs from the manifest (file corrupted or replaced)")
        try:
            with np.load(fpath) as z:
                missing = [k for k in REQUIRED if k not in z.files]
                if missing:
                    raise DatasetError(f"{fpath}: shard lacks the array(s) {', '.join(missing)}")
                keep = [k for k in z.files if k != ORIGIN and (samples or k not in SAMPLE_ARRAYS)]
                arrays = {k: z[k] for k in keep}
        except (OSError, ValueError) as exc:
            if isinstance(exc, DatasetError):
                raise
            raise DatasetError(f"{fpath}: unreadable shard ({exc})") from None
        shard = _from_arrays(path, manifest, arrays, samples)
        yield offset, shard
        offset += shard.num_problems


def _from_arrays(path: Path, manifest: dict[str, Any], arrays: dict[str, np.ndarray], samples: bool) -> Dataset:
    if not samples:
        arrays.update(_no_samples(arrays["start"].shape[1:], arrays["start"].dtype))
    return Dataset(
        path=path,
        manifest=manifest,
        problem_index=arrays["problem_index"],
        start=arrays["start"],
        goal=arrays["goal"],
        context={k[len(_CTX) :]: v for k, v in arrays.items() if k.startswith(_CTX)},
        sample_problem=arrays["sample_problem"].astype(np.int32, copy=False),
        state=arrays["state"],
        cost_to_go=arrays["cost_to_go"],
        exact=arrays["exact"],
    )


def load_dataset(
    path: str | os.PathLike, *, allow_incomplete: bool = False, verify: bool = True, samples: bool = True
) -> Dataset:
    """Load a dataset folder written by :func:`learnheur.data.generate`.

    An unfinished generation is refused unless ``allow_incomplete``; with ``verify`` each shard's
    sha256 is checked against the manifest. ``samples=False`` loads the problems only (their
    starts, goals and contexts; the sample arrays are empty): what a map-shaped model's training
    needs besides the labels it reads shard by shard (:func:`iter_shards`).
    """
    return concat_shards(
        shard for _, shard in iter_shards(path, allow_incomplete=allow_incomplete, verify=verify, samples=samples)
    )


def concat_shards(shards) -> Dataset:
    """Consecutive shards (:func:`iter_shards`) as one :class:`Dataset`, problems renumbered."""
    parts: dict[str, list[np.ndarray]] = {}
    contexts: dict[str, list[np.ndarray]] = {}
    path = manifest = None
    offset = 0
    for shard in shards:
        path, manifest = shard.path, shard.manifest
        for name in PROBLEM_ARRAYS + SAMPLE_ARRAYS:
            v = getattr(shard, name)
            parts.setdefault(name, []).append(v.astype(np.int64) + offset if name == "sample_problem" else v)
        for k, v in shard.context.items():
            contexts.setdefault(k, []).append(v)
        offset += shard.num_problems
    cat = {k: np.concatenate(v) for k, v in parts.items()}
    cat.update({_CTX + k: np.concatenate(v) for k, v in contexts.items()})
    return _from_arrays(path, manifest, cat, True)
